#!/usr/bin/env python3
"""Mutation check: do the tests notice a plausible one-line bug in the safety-critical code?

Each entry of ``tools/mutations.toml`` names a file under ``src/mpcteleop``, the text of one
line (or a unique substring of it), its replacement, a reason, and the tests to run. The project
(``src``, ``tests``, the docs and ``pyproject.toml``) is copied once to a temporary folder (a
snapshot: edits made while the check runs change nothing); each mutant is a copy of it with
the one mutation applied, and its tests run there with ``PYTHONPATH=<tmp>/src``. The working
tree is never written. A mutant is *killed* when a
test fails, *survives* when they all pass, and *times out* (counted as killed: a run that
hangs fails CI too) after ``--timeout``.

Before any mutant runs, every entry is checked (its text found exactly once, the mutated
file still Python and different code, its tests present) and the named tests must pass on
the unmutated copy; a bad entry or a failing baseline exits 2 naming the entry.

Compiled kernels
----------------
The kernels' cache folder is keyed by the sources of every module that defines kernels
(``mpcteleop._jit``), so a mutant of such a module finds no compiled code: each mutant has
its own key, and a cache folder per mutated module would not help. Instead each such mutant
gets a fresh cache seeded with the baseline's kernels of the modules that cannot reach the
mutated one through their imports (a kernel can only call kernels, and read globals, of
modules it imports): those are exactly the machine code the mutant would compile again.
The mutated module and every compiled module importing it (directly or not) compile anew,
so no stale code runs (numba issue #1833). Mutants of other modules share the baseline's
cache as it is (the key is unchanged).

Exit status: 0 when the share killed is at least ``--min-killed``, 1 below it, 2 for a bad
list, option or baseline.
"""

from __future__ import annotations

import argparse
import ast
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "mpcteleop"
COPIED = ("src", "tests", "docs", "benchmarks", "pyproject.toml", "README.md")
_IGNORED = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", "*.egg-info")
_FIELDS: dict[str, type] = {
    "name": str,
    "file": str,
    "find": str,
    "replace": str,
    "reason": str,
    "tests": list,
}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_FAILED = re.compile(r"^(?:FAILED|ERROR) (.+?)(?: - .*)?$", re.MULTILINE)  # -r summary
PYTEST_ARGS = ("-q", "-x", "-p", "no:cacheprovider", "-rfE")


class ListError(Exception):
    """A mutation list, option or baseline that cannot be used (exit 2)."""


@dataclass(frozen=True, slots=True)
class Mutation:
    """One entry of the list: ``find`` (unique in ``file``) becomes ``replace``."""

    name: str
    file: str  # relative to src/mpcteleop
    find: str
    replace: str
    reason: str
    tests: tuple[str, ...]  # pytest node ids or files, relative to the project
    where: str  # "<list>:<line>" of its [[mutation]] header

    @property
    def module(self) -> str:
        """Dotted module name relative to the package (``sim.watchdog``)."""
        return _module_name(Path(self.file))


@dataclass(frozen=True, slots=True)
class Outcome:
    """What the tests made of one mutant."""

    mutation: Mutation
    status: str  # killed, survived, timeout or error
    seconds: float
    detail: str  # the first failing test, or what went wrong


# ------------------------------------------------------------------ the list --------------


def load_mutations(path: Path, root: Path = ROOT) -> list[Mutation]:
    """The entries of the list at ``path``, each checked against the sources under ``root``.

    Raises
    ------
    ListError
        Naming the list's line and the entry for an unknown or missing key, a wrong type, a
        text not found exactly once, a mutant that is not Python or changes no code, or a
        test file that does not exist.
    """
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise ListError(f"{path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ListError(f"{path}: {exc}") from None
    extra = sorted(set(data) - {"mutation"})
    if extra:
        raise ListError(f"{path}: unknown top-level key {extra[0]!r}; entries are [[mutation]]")
    entries = data.get("mutation", [])
    if not isinstance(entries, list) or not entries:
        raise ListError(f"{path}: no [[mutation]] entries")
    heads = [i for i, s in enumerate(text.splitlines(), 1) if s.strip() == "[[mutation]]"]
    seen: dict[str, str] = {}
    out = []
    for i, entry in enumerate(entries):
        where = f"{path}:{heads[i] if len(heads) == len(entries) else '?'}"
        m = _entry(entry, where, root)
        if m.name in seen:
            raise ListError(f"{where}: name {m.name!r} already used at {seen[m.name]}")
        seen[m.name] = where
        out.append(m)
    return out


def _entry(entry: Any, where: str, root: Path) -> Mutation:
    if not isinstance(entry, dict):
        raise ListError(f"{where}: an entry is a table")
    label = f"{where} (mutation {entry.get('name')!r})"
    for key in entry:
        if key not in _FIELDS:
            raise ListError(f"{label}: unknown key {key!r}; known: {', '.join(_FIELDS)}")
    for key, kind in _FIELDS.items():
        if key not in entry:
            raise ListError(f"{label}: missing key {key!r}")
        if not isinstance(entry[key], kind) or not entry[key]:
            raise ListError(f"{label}: {key} must be a non-empty {kind.__name__}")
    if not _NAME.fullmatch(entry["name"]):
        raise ListError(f"{label}: name must be letters, digits, '_', '.', '-'")
    tests = entry["tests"]
    if not all(isinstance(t, str) and t for t in tests):
        raise ListError(f"{label}: tests must be a list of pytest node ids")
    m = Mutation(
        name=entry["name"], file=entry["file"], find=entry["find"], replace=entry["replace"],
        reason=entry["reason"], tests=tuple(tests), where=where,
    )  # fmt: skip
    _check(m, label, root)
    return m


def _check(m: Mutation, label: str, root: Path) -> None:
    """The mutation applies once, gives Python that differs from the original, and its
    tests exist."""
    rel = Path(m.file)
    source_path = root / "src" / PACKAGE / rel
    if rel.is_absolute() or ".." in rel.parts or rel.suffix != ".py" or not source_path.is_file():
        raise ListError(f"{label}: file {m.file!r} is not a module under src/{PACKAGE}")
    if "\n" in m.find or "\n" in m.replace:
        raise ListError(f"{label}: find and replace are parts of one line")
    source = source_path.read_text(encoding="utf-8")
    count = source.count(m.find)
    if count != 1:
        raise ListError(f"{label}: find {m.find!r} occurs {count} times in {m.file}, not once")
    mutated = apply(source, m)
    try:
        before, after = ast.parse(source), ast.parse(mutated)
    except SyntaxError as exc:
        raise ListError(f"{label}: the mutant is not Python: {exc.msg}") from None
    if ast.dump(before) == ast.dump(after):
        raise ListError(f"{label}: the mutant changes no code (an equivalent mutant)")
    for test in m.tests:
        file = test.split("::", 1)[0]
        if Path(file).is_absolute() or not (root / file).is_file():
            raise ListError(f"{label}: test file {file!r} not found under {root}")


def apply(source: str, m: Mutation) -> str:
    """``source`` with the mutation applied (its one occurrence of ``find`` replaced)."""
    return source.replace(m.find, m.replace, 1)


# ---------------------------------------------------------- compiled modules --------------


def _module_name(rel: Path) -> str:
    parts = list(rel.with_suffix("").parts)
    if parts and parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def compiled_modules(package: Path) -> tuple[str, ...]:
    """``COMPILED_MODULES`` of ``package/_jit.py``, read without importing it (numba)."""
    tree = ast.parse((package / "_jit.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        target: ast.expr | None = None
        if isinstance(node, ast.AnnAssign) and node.value is not None:
            target = node.target
        elif isinstance(node, ast.Assign) and len(node.targets) == 1:
            target = node.targets[0]
        if isinstance(target, ast.Name) and target.id == "COMPILED_MODULES":
            assert isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None
            return tuple(str(v) for v in ast.literal_eval(node.value))
    raise ListError(f"{package / '_jit.py'}: no COMPILED_MODULES")


def import_graph(package: Path) -> dict[str, set[str]]:
    """Package module -> the package modules it names in its imports.

    ``from .a import b`` names ``a`` and ``a.b`` (when ``b`` is a module). A parent package
    that is only executed on the way puts none of its names into the importer, so it is no
    edge; what a package re-exports is reached through its own imports."""
    modules = {_module_name(p.relative_to(package)): p for p in package.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        base = name.split(".") if is_pkg else name.split(".")[:-1]
        base = [b for b in base if b]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [_strip(a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    up = base[: len(base) - node.level + 1] if node.level > 1 else base
                    head = ".".join([*up, *(node.module or "").split(".")]).strip(".")
                else:
                    head = _strip(node.module or "")
                targets = [head, *(f"{head}.{a.name}".strip(".") for a in node.names)]
            found.update(targets)
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def _strip(dotted: str) -> str:
    """``mpcteleop.x.y`` -> ``x.y``; another package's module -> ``-`` (no match)."""
    if dotted == PACKAGE:
        return ""
    return dotted[len(PACKAGE) + 1 :] if dotted.startswith(PACKAGE + ".") else "-"


def stale_modules(package: Path, mutated: str) -> set[str]:
    """The compiled modules whose kernels may embed code of ``mutated``: it, and every
    compiled module that imports it directly or through other modules."""
    graph = import_graph(package)
    stale = {mutated}
    for name in compiled_modules(package):
        reach, todo = set(), [name]
        while todo:
            for dep in graph.get(todo.pop(), ()):
                if dep not in reach:
                    reach.add(dep)
                    todo.append(dep)
        if mutated in reach:
            stale.add(name)
    return stale


def seed_cache(base_key_dir: Path, key_dir: Path, stale: Iterable[str]) -> int:
    """Copy the baseline's compiled kernels into ``key_dir``, but those of ``stale`` modules
    (and any kernel outside the package); return the files copied."""
    prefixes = {(Path(PACKAGE, *m.split(".")[:-1]), m.split(".")[-1] + ".") for m in stale}
    copied = 0
    for src in base_key_dir.rglob("*"):
        rel = src.relative_to(base_key_dir)
        if not src.is_file() or rel.parts[0] != PACKAGE:
            continue
        if any(rel.parent == d and rel.name.startswith(p) for d, p in prefixes):
            continue
        (key_dir / rel.parent).mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, key_dir / rel)
        copied += 1
    return copied


# ----------------------------------------------------------------- running ----------------


def copy_project(dest: Path, root: Path = ROOT) -> None:
    """The parts of the project under ``root`` the tests read, with their modification
    times (numba's cache checks them)."""
    dest.mkdir(parents=True)
    for name in COPIED:
        src = root / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=_IGNORED)
        elif src.is_file():
            shutil.copy2(src, dest / name)


def _env(tree: Path, cache: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("MPCTELEOP_TEST_COMPILED_CACHE",)}
    env.update(PYTHONPATH=str(tree / "src"), MPCTELEOP_NUMBA_CACHE=str(cache))
    env.pop("NUMBA_CACHE_DIR", None)
    return env


def run_tests(
    tree: Path, cache: Path, tests: Sequence[str], timeout_s: float
) -> tuple[int | None, str, float]:
    """Run pytest on ``tests`` in ``tree``: (exit code, None on timeout; output; seconds).

    The tests run in their own process group, killed whole on a timeout (a test may have
    started a command of its own)."""
    t0 = time.monotonic()
    cmd = [sys.executable, "-m", "pytest", *PYTEST_ARGS, *tests]
    with subprocess.Popen(
        cmd, cwd=tree, env=_env(tree, cache), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, start_new_session=True,
    ) as proc:  # fmt: skip
        try:
            out, _ = proc.communicate(timeout=timeout_s)
            code: int | None = proc.returncode
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
            code = None
        except BaseException:  # interrupted: leave no test process behind
            os.killpg(proc.pid, signal.SIGKILL)
            raise
    return code, out, time.monotonic() - t0


def _ask(tree: Path, env: dict[str, str], expr: str) -> str:
    """``str(expr)`` evaluated by ``mpcteleop._jit`` of ``tree`` (its own process: numba)."""
    cmd = [sys.executable, "-c", f"from {PACKAGE} import _jit; print({expr})"]
    done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise ListError(f"cannot ask {PACKAGE}._jit for {expr}: {done.stderr.strip()[-400:]}")
    return done.stdout.strip()


def source_key(tree: Path, cache: Path) -> str:
    """``mpcteleop._jit.source_key()`` of the sources in ``tree``."""
    return _ask(tree, _env(tree, cache), "_jit.source_key()")


def seed_baseline(tree: Path, key_dir: Path) -> bool:
    """Copy the user's compiled kernels of these very sources (the cache folder the
    settings ask for, under the same key) into ``key_dir``; whether there were any.

    The same key means the same sources of every compiled module, and numba still checks
    each kernel against its file's time stamp, so nothing stale can load."""
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    user = Path(_ask(tree, env, "_jit.requested_root()[0]")) / key_dir.name
    if not user.is_dir():
        return False
    shutil.copytree(user, key_dir, dirs_exist_ok=True)
    return True


@dataclass(frozen=True, slots=True)
class Baseline:
    """The unmutated copy's kernels: its cache root and key folder name."""

    cache: Path
    key: str


def baseline(work: Path, mutations: Sequence[Mutation], timeout_s: float) -> Baseline:
    """Run every named test once on an unmutated copy; its kernels seed the mutants'.

    Raises
    ------
    ListError
        A test fails unmutated, or the copy does not import the package from itself.
    """
    tree, cache = work / "baseline", work / "cache-baseline"
    copy_project(work / "snapshot")  # what every mutant starts from: one state of the tree
    copy_project(tree, root=work / "snapshot")
    where = subprocess.run(
        [sys.executable, "-c", f"import {PACKAGE}; print({PACKAGE}.__file__)"],
        cwd=tree, env=_env(tree, cache), capture_output=True, text=True, check=False,
    )  # fmt: skip
    if not where.stdout.strip().startswith(str(tree)):
        raise ListError(f"the copy imports {PACKAGE} from {where.stdout.strip() or where.stderr}")
    key = source_key(tree, cache)
    seeded = seed_baseline(tree, cache / key)
    tests = list(dict.fromkeys(t for m in mutations for t in m.tests))
    _progress(f"baseline: {len(tests)} test ids, unmutated; kernels "
              + ("seeded from the user's cache" if seeded else "compiled cold"))  # fmt: skip
    code, out, seconds = run_tests(tree, cache, tests, timeout_s)
    if code != 0:
        failed = _FAILED.findall(out)
        what = f"{failed[0]} fails" if failed else f"pytest exit {code} (timeout: None)"
        raise ListError(f"baseline: the named tests must pass unmutated: {what}\n{out[-2000:]}")
    _progress(f"baseline: passed in {seconds:.0f} s")
    return Baseline(cache=cache, key=key)


def run_mutant(m: Mutation, work: Path, base: Baseline, timeout_s: float) -> Outcome:
    """Apply ``m`` to a fresh copy, run its tests, and remove the copy."""
    tree = work / f"m-{m.name}"
    copy_project(tree, root=work / "snapshot")
    target = tree / "src" / PACKAGE / m.file
    target.write_text(apply(target.read_text(encoding="utf-8"), m), encoding="utf-8")
    own_cache = work / f"cache-{m.name}"
    t0 = time.monotonic()
    try:
        key = source_key(tree, own_cache)
        cache = base.cache
        if key != base.key:  # a module that defines kernels: seed a cache of its own
            cache = own_cache
            stale = stale_modules(tree / "src" / PACKAGE, m.module)
            seed_cache(base.cache / base.key, own_cache / key, stale)
        code, out, _ = run_tests(tree, cache, m.tests, timeout_s)
    finally:
        shutil.rmtree(tree, ignore_errors=True)
        shutil.rmtree(own_cache, ignore_errors=True)
    seconds = time.monotonic() - t0
    failed = _FAILED.findall(out)
    if code is None:
        return Outcome(m, "timeout", seconds, f"no result within {timeout_s:g} s")
    if code == 0:
        return Outcome(m, "survived", seconds, "")
    if code in (1, 2) and failed:  # 2: a test module failed to import the mutant
        return Outcome(m, "killed", seconds, failed[0])
    return Outcome(m, "error", seconds, f"pytest exit {code}: {out.strip()[-300:]}")


def _progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


# ------------------------------------------------------------------ report ----------------


def killed_share(outcomes: Sequence[Outcome]) -> float:
    """Share of the mutants the tests caught (killed or timed out)."""
    caught = sum(o.status in ("killed", "timeout") for o in outcomes)
    return caught / len(outcomes) if outcomes else 1.0


def table(outcomes: Sequence[Outcome]) -> str:
    """The outcomes as a Markdown table: mutation, outcome, seconds, first failing test."""
    rows = ["| mutation | outcome | s | by |", "|---|---|---:|---|"]
    rows += [
        f"| {o.mutation.name} | {o.status} | {o.seconds:.0f} | "
        f"{(o.detail or '-').replace('|', chr(92) + '|')} |"
        for o in outcomes
    ]
    return "\n".join(rows)


def _args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0] if __doc__ else None)
    ap.add_argument("--list", type=Path, default=ROOT / "tools" / "mutations.toml",
                    help="the mutation list (default tools/mutations.toml)")  # fmt: skip
    ap.add_argument("--only", action="append", metavar="NAME", help="run this mutation only")
    ap.add_argument("--jobs", type=int, default=1, help="mutants run at once (default 1)")
    ap.add_argument("--min-killed", type=float, default=0.9,
                    help="least share of mutants killed for exit 0 (default 0.9)")  # fmt: skip
    ap.add_argument("--timeout", type=float, default=900.0,
                    help="seconds a mutant's tests may take, compilation included (default "
                    "900)")  # fmt: skip
    ap.add_argument("--check", action="store_true",
                    help="check the list only (every entry applies), run nothing")  # fmt: skip
    ns = ap.parse_args(argv)
    if ns.jobs < 1:
        ap.error(f"--jobs: at least 1, got {ns.jobs}")
    if not 0.0 <= ns.min_killed <= 1.0:
        ap.error(f"--min-killed: a share in [0, 1], got {ns.min_killed:g}")
    if not ns.timeout > 0.0:
        ap.error(f"--timeout: seconds > 0, got {ns.timeout:g}")
    return ns


def _stop(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # a terminated check cleans up as an interrupted one does


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check (module notes); the exit status."""
    ns = _args(argv)
    signal.signal(signal.SIGTERM, _stop)
    t0 = time.monotonic()
    try:
        mutations = load_mutations(ns.list)
        if ns.only:
            names = {m.name for m in mutations}
            unknown = [n for n in ns.only if n not in names]
            if unknown:
                raise ListError(f"--only: no mutation named {unknown[0]!r} in {ns.list}")
            mutations = [m for m in mutations if m.name in ns.only]
        if ns.check:
            print(f"{ns.list}: {len(mutations)} mutations apply")
            return 0
        work = Path(tempfile.mkdtemp(prefix="mpcteleop-mutation."))
        try:
            base = baseline(work, mutations, ns.timeout)
            outcomes = _run_all(mutations, work, base, ns)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    except ListError as exc:
        print(f"mutation_check: {exc}", file=sys.stderr)
        return 2
    share = killed_share(outcomes)
    print(table(outcomes))
    counts = {s: sum(o.status == s for o in outcomes) for s in ("killed", "timeout", "survived")}
    errors = len(outcomes) - sum(counts.values())
    print(
        f"\n{counts['killed'] + counts['timeout']}/{len(outcomes)} killed ({share:.0%}; "
        f"{counts['timeout']} by timeout), {counts['survived']} survived, {errors} errors; "
        f"{time.monotonic() - t0:.0f} s wall"
    )
    return 0 if share >= ns.min_killed else 1


def _run_all(
    mutations: Sequence[Mutation], work: Path, base: Baseline, ns: argparse.Namespace
) -> list[Outcome]:
    done: list[Outcome] = []

    def one(m: Mutation) -> Outcome:
        o = run_mutant(m, work, base, ns.timeout)
        done.append(o)
        _progress(f"[{len(done)}/{len(mutations)}] {m.name}: {o.status} ({o.seconds:.0f} s)"
                  + (f" {o.detail}" if o.detail else ""))  # fmt: skip
        return o

    with ThreadPoolExecutor(max_workers=ns.jobs) as pool:
        return list(pool.map(one, mutations))


if __name__ == "__main__":
    sys.exit(main())
