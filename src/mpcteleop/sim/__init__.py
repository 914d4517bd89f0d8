"""Worlds, scenarios, simulated operators, the multi-rate loop and its trace."""
