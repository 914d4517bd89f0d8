"""Consumers of a trace: metrics, figures and reports."""
