"""Documentation coverage: every public definition has a docstring, every CLI option a help,
every erratum cited in the code a section of docs/ERRATA.md that names existing code.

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
import re
from collections.abc import Iterator
from pathlib import Path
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


# docs/ERRATA.md: every erratum cited in the code has a section there, and every module and
# definition a section names exists, so the page cannot drift from the code it describes.

_ROOT = Path(__file__).resolve().parents[1]
_PACKAGE = _ROOT / "src" / "mpcteleop"
_ERRATA = _ROOT / "docs" / "ERRATA.md"
_ERRATUM = re.compile(r"\bE([0-9]{1,2})\b")
# A range of ids, "En-Em" or "En...Em", cites every id in it.
_ERRATUM_RANGE = re.compile(r"\bE([0-9]{1,2})\s*(?:-|\.\.\.)\s*E([0-9]{1,2})\b")
_SECTION = re.compile(r"^## E([0-9]{1,2})\b", re.MULTILINE)
_MODULE_ITEM = re.compile(r"^- (`[\w/]+\.py`.*(?:\n  .*)*)", re.MULTILINE)
_TICKED = re.compile(r"`([\w/.]+)`")


def errata_cited(text: str) -> set[int]:
    """The erratum ids ``text`` cites, ranges expanded; ruff's ``noqa`` codes are not ids."""
    text = re.sub(r"noqa:[^\n]*", "", text)
    ids = {int(m) for m in _ERRATUM.findall(text)}
    for lo, hi in _ERRATUM_RANGE.findall(text):
        ids.update(range(int(lo), int(hi) + 1))
    return ids


def errata_sections(doc: str) -> dict[int, str]:
    """Section text of ``doc`` by erratum id (a heading ``## E7 ...`` opens a section)."""
    heads = list(_SECTION.finditer(doc))
    ends = [h.start() for h in heads[1:]] + [len(doc)]
    return {int(h.group(1)): doc[h.start() : end] for h, end in zip(heads, ends, strict=True)}


def missing_names(section: str, root: Path, package: Path) -> tuple[list[str], list[Path]]:
    """What a section's list items name but the code lacks, and the src modules they name.

    An item reads ``- `path.py`: `name`, `Class.member` (a remark)``, over one or more lines:
    a path under ``tests/`` is relative to the repository, any other to the package. Of an
    item that names one module outside its remarks, the first part of each dotted name must
    be defined in that file (def, class or assignment at the start of a line) and the rest
    must occur in it as words.
    """
    missing: list[str] = []
    modules: list[Path] = []
    for item in _MODULE_ITEM.findall(section):
        for rel in (t for t in _TICKED.findall(item) if t.endswith(".py")):
            path = root / rel if rel.startswith("tests/") else package / rel
            if not path.is_file():
                missing.append(rel)
            elif not rel.startswith("tests/"):
                modules.append(path)
        ticked = _TICKED.findall(re.sub(r"\([^)]*\)", "", item))
        rel = ticked[0]
        path = root / rel if rel.startswith("tests/") else package / rel
        if not path.is_file() or any(t.endswith(".py") for t in ticked[1:]):
            continue
        source = path.read_text(encoding="utf-8")
        for name in ticked[1:]:
            head, *rest = name.split(".")
            defined = re.search(
                rf"^\s*(?:(?:async\s+)?def|class)\s+{head}\b|^{head}\s*[:=]", source, re.MULTILINE
            )
            if not defined or any(not re.search(rf"\b{part}\b", source) for part in rest):
                missing.append(f"{rel}: {name}")
    return missing, modules


def test_every_erratum_cited_in_the_code_has_a_section_in_order() -> None:
    cited: dict[int, set[str]] = {}
    files = sorted((_ROOT / "src").rglob("*.py")) + sorted((_ROOT / "tests").rglob("*.py"))
    for path in files:
        for e in errata_cited(path.read_text(encoding="utf-8")):
            cited.setdefault(e, set()).add(str(path.relative_to(_ROOT)))
    doc = _ERRATA.read_text(encoding="utf-8")
    ids = [int(m) for m in _SECTION.findall(doc)]
    assert ids == sorted(set(ids)), f"sections out of order or repeated: {ids}"
    absent = {f"E{e}": sorted(where) for e, where in sorted(cited.items()) if e not in ids}
    assert not absent, f"errata cited in the code without a section in docs/ERRATA.md: {absent}"
    assert ids == list(range(1, max(ids) + 1)), f"a gap in the numbering: {ids}"


def test_every_errata_section_names_src_modules_and_definitions_that_exist() -> None:
    sections = errata_sections(_ERRATA.read_text(encoding="utf-8"))
    assert sections
    for e, section in sections.items():
        missing, modules = missing_names(section, _ROOT, _PACKAGE)
        assert not missing, f"E{e} names what the code does not hold: {missing}"
        assert modules, f"E{e} names no module of src/mpcteleop"


def test_the_readme_points_at_the_errata_page() -> None:
    readme = (_ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/ERRATA.md" in readme
    assert "THESIS_NOTES" not in readme  # a file outside the repository
