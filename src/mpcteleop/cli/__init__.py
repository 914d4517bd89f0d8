"""Command-line interface: one module per subcommand, wired together in :mod:`.main`."""

from .main import build_parser, main

__all__ = ["build_parser", "main"]
