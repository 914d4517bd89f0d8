"""The compiled-code cache: its key, its folder and fallbacks, pruning, ``mpcteleop compile``,
and no compilation inside the loop's timed part.

Subprocess tests import a copy of the package from ``tmp_path`` where they check what is
written beside the sources, and run with a cache folder of their own. Tests run as root
here, where permissions do not stop writing: an unwritable folder is one under a regular
file, and a read-only one is read by a child without root's permission override (setpriv).
"""

from __future__ import annotations

import ast
import contextlib
import importlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
import types
import warnings
from collections.abc import Iterator
from pathlib import Path

import numba
import pytest
from numba.core.dispatcher import Dispatcher

import mpcteleop
from mpcteleop import _jit
from mpcteleop._jit import COMPILED_MODULES, choose_cache, prune, requested_root, source_key
from mpcteleop.avoidance.registry import ASSISTS
from mpcteleop.errors import CacheWarning

PACKAGE = Path(mpcteleop.__file__).resolve().parent
_SETTINGS = ("MPCTELEOP_NUMBA_CACHE", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME")
# Kernels are made by the jit decorator (as @jit, @_jit or a call) or by numba directly.
_COMPILES = re.compile(r"^\s*@\s*_?n?jit\b|\b_?n?jit\(|\bnumba\.n?jit\b", re.MULTILINE)


def _module_name(path: Path) -> str:
    return ".".join(path.relative_to(PACKAGE).with_suffix("").parts)


# ---------------------------------------------------------------- the list of modules


def test_every_module_that_compiles_is_listed_and_only_those() -> None:
    found = {
        _module_name(p) for p in PACKAGE.rglob("*.py") if _COMPILES.search(p.read_text("utf-8"))
    }
    assert found == set(COMPILED_MODULES)


def _code_names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _code_names(const)
    return names


def _import_origins(module: types.ModuleType) -> dict[str, str]:
    """Each name the module imports, and the module it comes from."""
    tree = ast.parse(Path(str(module.__file__)).read_text("utf-8"))
    origins: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = importlib.util.resolve_name("." * node.level + (node.module or ""),
                                               str(module.__package__))  # fmt: skip
            for alias in node.names:
                origins[alias.asname or alias.name] = base
        elif isinstance(node, ast.Import):
            for alias in node.names:
                origins[alias.asname or alias.name.split(".")[0]] = alias.name
    return origins


def _origin(module: types.ModuleType, name: str, origins: dict[str, str]) -> str:
    value = vars(module)[name]
    if isinstance(value, Dispatcher):
        return str(value.py_func.__module__)
    if isinstance(value, types.ModuleType):
        return value.__name__
    return origins.get(name, module.__name__)


def test_kernels_read_only_globals_of_listed_modules() -> None:
    """numba freezes a kernel's globals (kernels it calls, constants) into its machine code:
    each must come from a module whose source is in the key, or from outside the package."""
    listed = {f"mpcteleop.{m}" for m in COMPILED_MODULES}
    stray, kernels = [], 0
    for dotted in sorted(listed):
        module = importlib.import_module(dotted)
        origins = _import_origins(module)
        for kernel in vars(module).values():
            if not (isinstance(kernel, Dispatcher) and kernel.py_func.__module__ == dotted):
                continue
            kernels += 1
            for name in _code_names(kernel.py_func.__code__) & set(vars(module)):
                origin = _origin(module, name, origins)
                if origin.split(".")[0] == "mpcteleop" and origin not in listed:
                    stray.append(f"{dotted}.{kernel.py_func.__name__} reads {name} of {origin}")
    assert kernels > 40 and not stray


# ---------------------------------------------------------------- the key


@pytest.fixture
def package_copy(tmp_path: Path) -> Path:
    """A copy of the package's sources (no caches), under ``tmp_path/src``."""
    target = tmp_path / "src" / "mpcteleop"
    shutil.copytree(PACKAGE, target, ignore=shutil.ignore_patterns("__pycache__"))
    return target


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text("utf-8") + text, "utf-8")


def test_key_ignores_modules_that_compile_nothing(package_copy: Path) -> None:
    before = source_key(package_copy)
    assert before == source_key() and re.fullmatch(r"[0-9a-f]{16}", before)
    for name in ("report/html.py", "cli/main.py", "params.py", "avoidance/mpc/problem.py"):
        _append(package_copy / name, "\n# an edit\n")
    assert source_key(package_copy) == before


@pytest.mark.parametrize("module", COMPILED_MODULES)
def test_key_changes_with_each_compiled_module(package_copy: Path, module: str) -> None:
    before = source_key(package_copy)
    _append(package_copy.joinpath(*module.split(".")).with_suffix(".py"), "\n# an edit\n")
    assert source_key(package_copy) != before


def test_key_changes_with_the_numba_version(monkeypatch: pytest.MonkeyPatch) -> None:
    before = source_key()
    monkeypatch.setattr(numba, "__version__", "0.0.1")
    assert source_key() != before


# ---------------------------------------------------------------- the folder


@pytest.fixture
def temp_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """``tempfile.gettempdir()`` for the test: a fresh folder."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def _no_passwd(monkeypatch: pytest.MonkeyPatch) -> None:
    import pwd

    def missing(uid: int) -> None:
        raise KeyError(f"getpwuid(): uid not found: {uid}")

    monkeypatch.setattr(pwd, "getpwuid", missing)


def test_cache_root_follows_the_settings_in_order(tmp_path: Path, temp_dir: Path) -> None:
    home = tmp_path / "home"
    home.mkdir()
    env = {
        "MPCTELEOP_NUMBA_CACHE": str(tmp_path / "a"),
        "NUMBA_CACHE_DIR": str(tmp_path / "b"),
        "XDG_CACHE_HOME": str(tmp_path / "xdg"),
        "HOME": str(home),
    }
    assert requested_root(env) == (tmp_path / "a", "MPCTELEOP_NUMBA_CACHE")
    del env["MPCTELEOP_NUMBA_CACHE"]
    assert requested_root(env) == (tmp_path / "b", "NUMBA_CACHE_DIR")
    del env["NUMBA_CACHE_DIR"]
    assert requested_root(env) == (tmp_path / "xdg" / "mpcteleop" / "numba", "XDG_CACHE_HOME")
    env["XDG_CACHE_HOME"] = "relative/cache"  # the XDG spec: ignored
    assert requested_root(env) == (home / ".cache" / "mpcteleop" / "numba", "HOME")


def _nowhere(tmp_path: Path) -> str:
    """A path that cannot be created: under a regular file."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a regular file: nothing can be created under it")
    return str(blocker / "home")


@pytest.mark.parametrize("home", ["unset", "nowhere"])
def test_cache_root_without_a_home_is_the_user_temp_folder(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, temp_dir: Path, home: str
) -> None:
    _no_passwd(monkeypatch)
    env = {} if home == "unset" else {"HOME": _nowhere(tmp_path)}
    user = temp_dir / f"mpcteleop-{os.getuid()}" / "numba"
    assert requested_root(env) == (user, "temp")
    info = choose_cache("0123456789abcdef", env)
    assert info.folder == user / "0123456789abcdef" and info.as_requested and not info.warning


@pytest.mark.parametrize("planted", ["writable by all", "owned by another user"])
def test_a_temp_folder_others_can_write_is_not_used(temp_dir: Path, planted: str) -> None:
    """Cached machine code is run: a temp folder another user made, or can write, could
    hold theirs."""
    folder = temp_dir / f"mpcteleop-{os.getuid()}"
    folder.mkdir()
    if planted == "writable by all":
        os.chmod(folder, 0o777)
    elif os.geteuid() == 0:
        os.chown(folder, 4242, 4242)
    else:
        pytest.skip("only root can give a folder to another user")
    blocker = temp_dir / "file"
    blocker.write_text("a regular file: nothing can be created under it")
    info = choose_cache("0123456789abcdef", {"MPCTELEOP_NUMBA_CACHE": str(blocker / "sub")})
    assert info.folder is None and "every process compiles" in info.warning
    assert list(folder.iterdir()) == []


def test_unwritable_folder_falls_back_to_the_user_temp_folder(temp_dir: Path) -> None:
    blocker = temp_dir / "file"
    blocker.write_text("a regular file: nothing can be created under it")
    info = choose_cache("0123456789abcdef", {"MPCTELEOP_NUMBA_CACHE": str(blocker / "sub")})
    assert info.folder == temp_dir / f"mpcteleop-{os.getuid()}" / "numba" / "0123456789abcdef"
    assert info.writable and not info.as_requested
    assert str(blocker / "sub") in info.warning and "MPCTELEOP_NUMBA_CACHE" in info.warning


# ---------------------------------------------------------------- pruning


def _key_dirs(root: Path) -> set[str]:
    return {p.name for p in root.iterdir() if p.is_dir() and not p.is_symlink()}


def _old_keys(root: Path, n: int) -> list[str]:
    """n key folders, the later the more recently used."""
    names = [f"{i:016x}" for i in range(1, n + 1)]
    for age, name in enumerate(reversed(names)):
        (root / name / "mpcteleop").mkdir(parents=True)
        stamp = 1_000_000 - 1000 * age
        os.utime(root / name, (stamp, stamp))
    return names


def test_prune_keeps_the_most_recently_used_key_folders(tmp_path: Path) -> None:
    old = _old_keys(tmp_path, 5)
    (tmp_path / "notes").mkdir()  # not a key: never touched
    (tmp_path / "abcdefabcdefabcd").write_text("a file named like a key")
    outside = tmp_path.parent / f"{tmp_path.name}-target"
    outside.mkdir()
    (tmp_path / "bbbbbbbbbbbbbbbb").symlink_to(outside, target_is_directory=True)
    (tmp_path / "ffffffffffffffff").mkdir()  # the current key
    removed = prune(tmp_path, "ffffffffffffffff", keep=3)
    assert {p.name for p in removed} == set(old[:3])
    assert _key_dirs(tmp_path) == {"ffffffffffffffff", *old[3:], "notes"}
    assert (tmp_path / "abcdefabcdefabcd").is_file() and outside.is_dir()


def test_a_new_key_folder_prunes_its_old_siblings(tmp_path: Path) -> None:
    old = _old_keys(tmp_path, 4)
    info = choose_cache("ffffffffffffffff", {"MPCTELEOP_NUMBA_CACHE": str(tmp_path)})
    assert info.as_requested
    assert _key_dirs(tmp_path) == {"ffffffffffffffff", *old[-(_jit.KEEP_KEYS - 1) :]}


def test_an_existing_key_folder_prunes_nothing_and_counts_as_used(tmp_path: Path) -> None:
    old = _old_keys(tmp_path, 4)
    info = choose_cache(old[0], {"MPCTELEOP_NUMBA_CACHE": str(tmp_path)})
    assert info.as_requested and _key_dirs(tmp_path) == set(old)
    newest = max(tmp_path.iterdir(), key=lambda p: p.stat().st_mtime)
    assert newest.name == old[0]  # the least recently used one is now the most recent


# ---------------------------------------------------------------- corrupt cache files


def _cube(x: float) -> float:
    """A small kernel for the cache-file tests."""
    return x * x * x


@pytest.fixture
def cube_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A key folder of the test's own, used by every kernel compiled in the test."""
    folder = tmp_path / "cache" / "0123456789abcdef"
    folder.mkdir(parents=True)
    info = _jit.CacheInfo(key=folder.name, requested=folder.parent,
                          origin="MPCTELEOP_NUMBA_CACHE", folder=folder, writable=True)  # fmt: skip
    monkeypatch.setattr(_jit, "cache_info", lambda: info)
    return folder


def _cache_warnings(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, CacheWarning)]


@pytest.mark.parametrize("suffix", ["nbi", "nbc"], ids=["index", "data"])
@pytest.mark.parametrize("content", [b"", b"not a pickle at all"], ids=["empty", "garbage"])
def test_a_corrupt_cache_file_is_recompiled_and_rewritten_with_one_warning(
    cube_cache: Path, suffix: str, content: bytes
) -> None:
    """A new dispatcher of the same function loads from the files, not from memory."""
    first = _jit.jit(_cube)
    assert first(1.5) == 3.375 and not first.stats.cache_hits
    (corrupt,) = cube_cache.rglob(f"*.{suffix}")
    corrupt.write_bytes(content)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        repaired = _jit.jit(_cube)
        assert repaired(1.5) == 3.375
    said = _cache_warnings(caught)
    assert len(said) == 1 and str(corrupt) in said[0], said
    assert not repaired.stats.cache_hits and corrupt.read_bytes() != content
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = _jit.jit(_cube)
        assert loaded(-2.0) == -8.0
    assert sum(loaded.stats.cache_hits.values()) == 1 and not _cache_warnings(caught)


# ---------------------------------------------------------------- in a fresh process


def _env(src: Path | None = None, **settings: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in _SETTINGS}
    env["PYTHONPATH"] = str(src if src is not None else PACKAGE.parent)
    env.update(settings)
    return env


def _python(code: str, env: dict[str, str], *prefix: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*prefix, sys.executable, "-W", "always", "-c", textwrap.dedent(code)],
        capture_output=True, text=True, env=env, timeout=900,
    )  # fmt: skip


_TWO_KERNELS = """
    import numpy as np
    import mpcteleop
    from mpcteleop.geometry import point_segment_distance2_xy
    from mpcteleop.robot import arc_step
    assert mpcteleop.__file__.startswith({src!r}), mpcteleop.__file__
    assert arc_step(np.zeros(3), 1.0, 0.0, 0.5)[0] == 0.5
    assert point_segment_distance2_xy(0.0, 0.0, np.array([1.0, -1.0, 1.0, 1.0])) == 1.0
"""


def _numba_files(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*.nb[ic]"))


def test_unwritable_cache_warns_once_and_compiles_into_the_user_temp_folder(
    package_copy: Path, tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a regular file: nothing can be created under it")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = _env(package_copy.parent, MPCTELEOP_NUMBA_CACHE=str(blocker / "sub"), TMPDIR=str(tmp))
    out = _python(_TWO_KERNELS.format(src=str(package_copy)), env)
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("CacheWarning:") == 1 and str(blocker / "sub") in out.stderr
    assert _numba_files(tmp / f"mpcteleop-{os.getuid()}" / "numba")
    assert _numba_files(package_copy) == []  # never numba's __pycache__ beside the sources


def test_nothing_writable_warns_once_and_compiles_in_the_process(
    package_copy: Path, tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a regular file: nothing can be created under it")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    (tmp / f"mpcteleop-{os.getuid()}").write_text("the temp fallback cannot be made either")
    env = _env(package_copy.parent, MPCTELEOP_NUMBA_CACHE=str(blocker / "sub"), TMPDIR=str(tmp))
    out = _python(_TWO_KERNELS.format(src=str(package_copy)), env)
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("CacheWarning:") == 1 and "every process compiles" in out.stderr
    assert _numba_files(package_copy) == [] and _numba_files(tmp) == []


_NO_PASSWD = """
    import pwd

    def missing(uid):
        raise KeyError(uid)

    pwd.getpwuid = missing  # as for a uid without a passwd entry (a container's)
"""
_CLI = """
    import runpy, sys

    sys.argv = ["mpcteleop", *{args!r}]
    runpy.run_module("mpcteleop.cli", run_name="__main__")
"""


@pytest.mark.parametrize("home", ["unset", "nowhere"])
def test_commands_run_without_a_home(tmp_path: Path, home: str) -> None:
    env = _env(TMPDIR=str(tmp_path))
    env.pop("HOME", None)
    if home == "nowhere":
        env["HOME"] = _nowhere(tmp_path)
    out = _python(_NO_PASSWD + _CLI.format(args=["scenarios"]), env)
    assert out.returncode == 0, out.stderr
    assert "corridor" in out.stdout and "Error" not in out.stderr
    kernels = _python(_NO_PASSWD + _TWO_KERNELS.format(src=str(PACKAGE)), env)
    assert kernels.returncode == 0, kernels.stderr
    assert "CacheWarning" not in kernels.stderr
    assert _numba_files(tmp_path / f"mpcteleop-{os.getuid()}" / "numba")


def test_compile_into_an_unwritable_folder_exits_2_naming_it(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a regular file: nothing can be created under it")
    env = _env(MPCTELEOP_NUMBA_CACHE=str(blocker / "sub"), TMPDIR=str(tmp_path))
    out = subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", "compile"],
        capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert out.returncode == 2
    assert "MPCTELEOP_NUMBA_CACHE" in out.stderr and str(blocker / "sub") in out.stderr


def _without_write_permission() -> list[str]:
    """A command prefix under which this user cannot write a folder of mode 0555: nothing
    for a normal user; for root, root without its permission-override capabilities."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: cannot make a folder read-only")
    return ["setpriv", "--bounding-set=-dac_override,-dac_read_search,-fowner"]


@contextlib.contextmanager
def _made_read_only(folder: Path) -> Iterator[None]:
    paths = [folder, *folder.rglob("*")]
    for path in paths:
        path.chmod(0o555 if path.is_dir() else 0o444)
    try:
        yield
    finally:
        for path in paths:
            path.chmod(0o755 if path.is_dir() else 0o644)


def test_a_read_only_cache_lacking_a_kernel_compiles_it_with_one_warning(
    package_copy: Path, tmp_path: Path
) -> None:
    read_only = _without_write_permission()
    cache, tmp = tmp_path / "cache", tmp_path / "tmp"
    tmp.mkdir()
    env = _env(package_copy.parent, MPCTELEOP_NUMBA_CACHE=str(cache), TMPDIR=str(tmp))
    one = """
        import numpy as np
        from mpcteleop.robot import arc_step
        arc_step(np.zeros(3), 1.0, 0.0, 0.5)
    """
    assert _python(one, env).returncode == 0  # the cache holds arc_step only
    two = (
        _TWO_KERNELS.format(src=str(package_copy))
        + """
    from mpcteleop._jit import cache_info
    print(cache_info())
    """
    )
    with _made_read_only(cache):
        out = _python(two, env, *read_only)
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("CacheWarning:") == 1 and "read-only" in out.stderr
    assert f"folder={cache / source_key(package_copy)!r}" in out.stdout
    assert "writable=False" in out.stdout
    assert _numba_files(tmp) == [] and _numba_files(package_copy) == []


_READ_ONLY_RUN = """
    import json
    from numba.core import event
    from mpcteleop._jit import cache_info
    from mpcteleop.avoidance.registry import ASSISTS
    from mpcteleop.config import preset
    from mpcteleop.sim.session import RunSpec, simulate

    folder = {folder!r}
    try:
        open(folder + "/probe", "w")
        writable = True
    except PermissionError:
        writable = False
    with event.install_recorder("numba:compile") as recorder:
        for name in sorted(ASSISTS):
            simulate(RunSpec(scenario="corridor", assist=name, duration_s=0.3), preset("thesis"))
    compiled = [str(e.data["dispatcher"]) for _, e in recorder.buffer if e.is_start]
    info = cache_info()
    print(json.dumps(dict(writable=writable, compiled=compiled, folder=str(info.folder),
                          saves=info.writable)))
"""


def _seeded_from_a_compile(cache: Path) -> None:
    """Copy into ``cache`` what an earlier `mpcteleop compile` of these sources wrote, when
    ``$MPCTELEOP_TEST_COMPILED_CACHE`` names a copy of its cache taken right after it
    (`.ci/run` takes one), so that CI does not compile every kernel twice. The copy holds
    only what `compile` wrote, so a kernel it misses is still missed here. Without it the
    test compiles every kernel itself (about a minute)."""
    root = os.environ.get("MPCTELEOP_TEST_COMPILED_CACHE")
    folder = Path(root) / source_key() if root else None
    if folder is not None and folder.is_dir():
        shutil.copytree(folder, cache / folder.name)


@pytest.mark.slow
def test_compile_then_a_read_only_cache_loads_every_kernel(tmp_path: Path) -> None:
    read_only = _without_write_permission()
    cache, tmp = tmp_path / "cache", tmp_path / "tmp"
    tmp.mkdir()
    _seeded_from_a_compile(cache)
    env = _env(MPCTELEOP_NUMBA_CACHE=str(cache), TMPDIR=str(tmp))
    out = subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", "compile"],
        capture_output=True, text=True, env=env, timeout=1800,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    folder = cache / source_key()
    assert str(folder) in out.stdout and re.search(r"in \d+\.\d s", out.stdout)
    with _made_read_only(cache):
        run = _python(_READ_ONLY_RUN.format(folder=str(folder)), env, *read_only)
        simulate = subprocess.run(
            [*read_only, sys.executable, "-m", "mpcteleop.cli", "simulate", "--scenario",
             "corridor", "--assist", "mpc-lines", "--duration", "0.5", "--quiet", "--out",
             str(tmp_path / "run")],
            capture_output=True, text=True, env=env, timeout=900,
        )  # fmt: skip
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert not result["writable"], "the folder was not read-only for the child"
    assert result["folder"] == str(folder) and not result["saves"]
    assert result["compiled"] == []
    assert "CacheWarning" not in run.stderr
    assert simulate.returncode == 0, simulate.stderr
    assert "CacheWarning" not in simulate.stderr
    assert _numba_files(tmp) == []


# ---------------------------------------------------------------- the loop's clock

_TIMED_LOOP = """
    import json
    from numba.core import event
    import mpcteleop.sim.loop as loop
    from mpcteleop.config import preset
    from mpcteleop.sim.session import RunSpec, simulate

    phase = ["build"]
    counts = dict(build=0, warmup=0, loop=0)
    warm_up = loop._warm_up

    def phased(blocks):
        phase[0] = "warmup"
        try:
            return warm_up(blocks)
        finally:
            phase[0] = "loop"

    class Count(event.Listener):
        # numba takes its compiler lock to compile a kernel or to load one from the cache
        def on_start(self, ev):
            counts[phase[0]] += 1

        def on_end(self, ev):
            pass

    loop._warm_up = phased
    event.register("numba:compiler_lock", Count())
    spec = RunSpec(scenario="corridor", assist={assist!r}, duration_s=1.0)
    manifest = simulate(spec, preset("thesis")).manifest
    print(json.dumps(dict(counts=counts, manifest=manifest)))
"""


@pytest.mark.parametrize("assist", sorted(ASSISTS))
def test_no_kernel_is_compiled_or_loaded_after_the_clock_starts(assist: str) -> None:
    """Each run in a fresh process, so that its kernels are not in memory already: the
    warm-ups compile or load them all, the timed loop none."""
    out = _python(_TIMED_LOOP.format(assist=assist), _env())
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    counts, manifest = result["counts"], result["manifest"]
    assert counts["build"] + counts["warmup"] > 0 and counts["loop"] == 0
    assert manifest["warmup_s"] > 0.0
    assert manifest["realtime_factor"] == pytest.approx(
        manifest["duration_s"] / manifest["wall_time_s"]
    )
