"""Documentation coverage: every public definition has a docstring, every CLI option a help.

Public means a name without a leading underscore in a module whose dotted path has no
underscore-prefixed component. A definition counts for the module that defines it
(``obj.__module__``), not for those that re-export it. Each definition needs its own docstring:
an override does not inherit its base's, and a dataclass does not count the signature that
``dataclasses`` writes into an empty ``__doc__``. Dunder methods (the dataclass-generated ones
among them) are exempt.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib
import inspect
import pkgutil
from collections.abc import Iterator
from types import ModuleType
from typing import Any

import pytest

import mpcteleop


def _is_public_module(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split("."))


def _public_modules() -> tuple[list[ModuleType], dict[str, str]]:
    """The importable public modules, and the skipped ones with the missing package each needs.

    Only a third-party package that is not installed (an optional extra) is a skip; any
    other import error, in the package's own code or in an installed dependency, fails.
    """
    modules: list[ModuleType] = [mpcteleop]
    skipped: dict[str, str] = {}
    names = [
        info.name
        for info in pkgutil.walk_packages(
            mpcteleop.__path__, prefix="mpcteleop.", onerror=lambda name: None
        )
    ]
    for name in sorted(names):
        if not _is_public_module(name):
            continue
        try:
            modules.append(importlib.import_module(name))
        except ModuleNotFoundError as exc:
            package = (exc.name or "").split(".")[0]
            if not package or package == "mpcteleop":
                raise
            skipped[name] = package
    return modules, skipped


def _own_doc(obj: Any) -> str:
    """The docstring ``obj`` itself carries (not one inherited or generated), stripped."""
    if isinstance(obj, (staticmethod, classmethod)):
        obj = obj.__func__
    if isinstance(obj, property):
        obj = obj.fget
    elif isinstance(obj, functools.cached_property):
        obj = obj.func
    if inspect.isclass(obj):
        doc = obj.__dict__.get("__doc__")
        if (
            dataclasses.is_dataclass(obj)
            and isinstance(doc, str)
            and doc.startswith(obj.__name__ + "(")
        ):
            return ""  # the signature dataclasses writes: ``Name(field: type, ...)``
    else:
        doc = getattr(obj, "__doc__", None)
    return inspect.cleandoc(doc) if isinstance(doc, str) else ""


def _is_routine(obj: Any) -> bool:
    """A function as written in a module: plain, wrapped (lru_cache) or compiled (numba)."""
    return inspect.isfunction(obj) or (callable(obj) and hasattr(obj, "__wrapped__"))


def _methods(cls: type) -> Iterator[tuple[str, Any]]:
    """The public methods and properties ``cls`` defines in its own body."""
    for name, attr in vars(cls).items():
        if name.startswith("_"):
            continue
        target = attr.__func__ if isinstance(attr, (staticmethod, classmethod)) else attr
        if isinstance(attr, (property, functools.cached_property)) or (
            _is_routine(target) and getattr(target, "__module__", None) == cls.__module__
        ):
            yield name, attr


def _undocumented(module: ModuleType) -> Iterator[str]:
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isclass(obj):
            if not _own_doc(obj):
                yield f"{module.__name__}.{name}"
            for method, attr in _methods(obj):
                if not _own_doc(attr):
                    yield f"{module.__name__}.{name}.{method}"
        elif _is_routine(obj) and not _own_doc(obj):
            yield f"{module.__name__}.{name}"


def test_every_public_definition_has_a_docstring() -> None:
    modules, skipped = _public_modules()
    missing = [entry for module in modules for entry in _undocumented(module)]
    assert not missing, f"{len(missing)} public definitions lack a docstring:\n" + "\n".join(
        missing
    )
    if skipped:
        reasons = ", ".join(f"{name} (needs {package})" for name, package in skipped.items())
        pytest.skip(
            f"{len(modules)} modules documented; not importable without an optional extra: "
            f"{reasons}"
        )


# argparse has no public way to list a parser's actions; its private attributes are stable
# since Python 3.2 and are what ``format_help`` itself reads.


def _parsers(
    parser: argparse.ArgumentParser, path: str
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, f"{path} {name}")


def _missing_help(parser: argparse.ArgumentParser, path: str) -> Iterator[str]:
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help for choice in action._choices_actions}
            for name in action.choices:
                if not helps.get(name):
                    yield f"{path} {name}"
            continue
        if not action.help:
            label = "/".join(action.option_strings) or action.dest
            yield f"{path}: {label}"


def test_every_cli_command_and_option_has_a_help() -> None:
    from mpcteleop.cli import build_parser

    missing = [
        entry
        for path, parser in _parsers(build_parser(), "mpcteleop")
        for entry in _missing_help(parser, path)
    ]
    assert not missing, f"{len(missing)} commands or options lack a help:\n" + "\n".join(missing)
