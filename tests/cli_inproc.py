"""Run the ``mpcteleop`` command in the test's own process.

A refusal check (exit code 2, a message naming the place, no traceback) learns nothing from
a new interpreter, and each one costs a second of imports; :func:`run_cli` calls the same
entry point with the same streams instead. What a subprocess would print, it returns: the
exit code, stdout, stderr (argparse's usage errors, warnings as Python prints them, and the
traceback of an exception the command let escape, which then exits 1).
"""

from __future__ import annotations

import contextlib
import io
import traceback
import warnings
from dataclasses import dataclass

from mpcteleop.cli import main


@dataclass(frozen=True)
class CliResult:
    """What a run of the command left: its exit code and what it printed."""

    returncode: int
    stdout: str
    stderr: str


def run_cli(*args: str) -> CliResult:
    """``mpcteleop ARGS...`` in this process (module notes)."""
    out, err = io.StringIO(), io.StringIO()

    def show(message, category, filename, lineno, file=None, line=None):  # type: ignore[no-untyped-def]
        err.write(warnings.formatwarning(message, category, filename, lineno, line))

    with (
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(),
    ):
        warnings.simplefilter("default")  # as a fresh interpreter: each warning once a place
        warnings.showwarning = show
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's usage errors
            code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
        except Exception:
            traceback.print_exc(file=err)
            code = 1
    return CliResult(code, out.getvalue(), err.getvalue())
