"""Bad input refused where it is read, quiet misreads told: every project error pickles (a
sweep's workers send them back), a sweep reads its maps before any run, a non-bag or a
garbage trace exits 2 naming the file, a map that may be cut short warns, a hand pushing
beyond the watchdog's bound and a key given twice are refused."""

from __future__ import annotations

import concurrent.futures as cf
import inspect
import pickle
import warnings
from pathlib import Path

import numpy as np
import pytest

from mpcteleop import errors
from mpcteleop.bench.executors import ProcessPoolExecutor
from mpcteleop.cli import main
from mpcteleop.config import load_params
from mpcteleop.errors import ConfigError, FormatError, InputWarning
from mpcteleop.io.mobilesim import parse_map
from mpcteleop.sim.world import load_world

ROOM_LINES = "LINES\n0 0 3000 0\n3000 0 3000 3000\n3000 3000 0 3000\n0 3000 0 0\n"


def _error_classes() -> list[type[BaseException]]:
    """Every exception and warning class :mod:`mpcteleop.errors` defines."""
    return [
        c
        for _, c in inspect.getmembers(errors, inspect.isclass)
        if issubclass(c, BaseException) and c.__module__ == errors.__name__
    ]


def _sample(cls: type[BaseException]) -> BaseException:
    """An instance, each parameter of the project's own ``__init__`` filled by its
    annotation (a line number, else text); one message for the built-in one."""
    own = next((c for c in cls.__mro__ if "__init__" in vars(c) and c.__module__ ==
                errors.__name__), None)  # fmt: skip
    if own is None:
        return cls("the message")
    params = list(inspect.signature(own.__init__, eval_str=True).parameters.values())[1:]
    return cls(*(7 if "int" in str(p.annotation) else f"{p.name}-value" for p in params))


@pytest.mark.parametrize("cls", _error_classes(), ids=lambda c: c.__name__)
def test_every_project_error_pickles_with_its_message(cls: type[BaseException]) -> None:
    err = _sample(cls)
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is cls and str(back) == str(err) and back.args == err.args
    assert vars(back) == vars(err)


def test_an_error_in_a_worker_reaches_the_sweep_whole(tmp_path: Path) -> None:
    bad = tmp_path / "bad.map"
    bad.write_text("2D-Map\nLINES\n0 0 3000\n")
    with ProcessPoolExecutor(1) as pool:
        future = pool.submit(load_world, str(bad))
        with pytest.raises(FormatError) as err:
            future.result()
        assert not isinstance(err.value, cf.process.BrokenProcessPool)
    assert err.value.line == 3 and "needs 4 numbers" in str(err.value)


SWEEP = ["bench", "closed-loop", "--runs", "2", "--methods", "none", "--kinds", "map,corridor"]


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("2D-Map\n" + ROOM_LINES + "0 0 1\nDATA\n", "bad.map:7: a LINES row needs 4 numbers"),
        ("2D-Map\nLINES\nDATA\n", "bad.map: the map has no walls"),
        ("not a map\n", "bad.map:1: not a 2D-Map file"),
    ],
)
def test_sweep_refuses_a_bad_map_before_any_run(
    tmp_path: Path, capsys, text: str, fragment: str
) -> None:
    bad, out = tmp_path / "bad.map", tmp_path / "sweep"
    bad.write_text(text)
    code = main([*SWEEP, "--workers", "1", "--maps", str(bad), "--out", str(out), "--quiet"])
    assert code == 2 and fragment in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("notes.txt", b"hello\n"),
        ("office.map", b"2D-Map\n" + ROOM_LINES.encode()),
        ("random.bag", bytes(range(256)) * 8),
        ("empty", None),
        ("run", {"trace.npz": b"x", "manifest.json": b"{}"}),
        ("broken", {"metadata.yaml": b"rosbag2_bagfile_information: {version: 5}\n"}),
    ],
)
def test_replay_of_what_is_not_a_bag_exits_2_naming_it(
    tmp_path: Path, capsys, name: str, content: bytes | dict[str, bytes] | None
) -> None:
    pytest.importorskip("rosbags")
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.mkdir()
        for member, data in (content or {}).items():
            (path / member).write_bytes(data)
    assert main(["replay", str(path), "--out", str(tmp_path / "out")]) == 2
    assert f"{path}:" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def _corrupt(run: Path, how: str) -> None:
    npz = run / "trace.npz"
    arrays = dict(np.load(npz))
    if how == "garbage":
        npz.write_bytes(bytes(range(256)) * 4)
    elif how == "truncated":
        npz.write_bytes(npz.read_bytes()[:-200])
    elif how == "pickled":
        np.savez(npz, t=np.array([{"a": 1}], dtype=object))
    elif how == "missing":
        del arrays["x_s"]
        np.savez(npz, **arrays)
    elif how == "short":
        arrays["f_c"] = arrays["f_c"][:-1]
        np.savez(npz, **arrays)
    elif how == "late-sweep":
        arrays["sonar_t"] = arrays["sonar_t"] + 1e6
        np.savez(npz, **arrays)
    elif how == "manifest":
        (run / "manifest.json").write_text("[1, 2]")


@pytest.mark.parametrize(
    ("how", "fragment"),
    [
        ("garbage", "trace.npz: not a numpy .npz archive"),
        ("truncated", "trace.npz: not a"),
        ("pickled", "trace.npz: not a readable numpy .npz archive"),
        ("missing", "no signal(s) ['x_s']"),
        ("short", "signal 'f_c' has shape"),
        ("late-sweep", "signal 'sonar_t' holds times outside"),
        ("manifest", "manifest.json: not a run manifest"),
    ],
)
def test_export_of_a_garbage_run_folder_exits_2_naming_the_file(
    tmp_path: Path, capsys, how: str, fragment: str
) -> None:
    pytest.importorskip("rosbags")
    from mpcteleop.config import preset
    from mpcteleop.sim.session import RunSpec, simulate

    run = simulate(RunSpec(scenario="wall", duration_s=0.5), preset("thesis")).save(tmp_path / "r")
    _corrupt(run, how)
    assert main(["export", str(run), str(tmp_path / "bag")]) == 2
    assert fragment in capsys.readouterr().err
    assert not (tmp_path / "bag").exists()


def test_a_map_that_ends_inside_lines_warns() -> None:
    with pytest.warns(InputWarning, match="ends inside its LINES section"):
        m = parse_map("2D-Map\n" + ROOM_LINES, source="room.map")
    assert m.lines.shape == (4, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        parse_map("2D-Map\n" + ROOM_LINES + "DATA\n")  # its DATA follows: whole
        parse_map("2D-Map\nNumLines: 4\n" + ROOM_LINES)  # counted: checked, not guessed


def test_a_map_without_walls_warns() -> None:
    with pytest.warns(InputWarning, match="no walls"):
        parse_map("2D-Map\nLINES\nDATA\n100 200\n")


def test_a_real_map_cut_at_a_row_without_its_count_warns(shared_data: Path) -> None:
    text = (shared_data / "maps" / "office.map").read_text().splitlines()
    rows = [s for s in text if not s.startswith("NumLines:")]
    cut = "\n".join(rows[: rows.index("LINES") + 100]) + "\n"
    with pytest.warns(InputWarning, match=r"cut short \(99 walls read\)"):
        parse_map(cut, source="office-cut.map")


def test_the_command_prints_the_warning_in_its_style(tmp_path: Path, capsys) -> None:
    room = tmp_path / "room.map"
    room.write_text("2D-Map\n" + ROOM_LINES)
    args = ["simulate", "--world", str(room), "--start=1.5,1.5,0", "--operator", "careless"]
    assert main([*args, "--duration", "0.01", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"mpcteleop: warning: {room}: the file ends inside its LINES section" in err


def test_a_push_beyond_the_watchdogs_bound_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "p.toml"
    f.write_text("[operator]\npush = [1e9, 0, 0]\n")
    with pytest.raises(ConfigError, match=r"operator.push = \[1000000000.0, 0.0, 0.0\]"):
        load_params(f)
    f.write_text("[operator]\npush = [4, 0, 0]\n[watchdog]\nhand_force_max = [3, 3, 1]\n")
    with pytest.raises(
        ConfigError, match=r"p.toml: operator.push = .* watchdog.hand_force_max = \[3"
    ):
        load_params(f)
    f.write_text("[operator]\npush = [100, -100, 10]\n")  # at the bound: every sample kept
    assert load_params(f).operator.push == (100.0, -100.0, 10.0)


@pytest.mark.parametrize(
    ("name", "text", "fragment"),
    [
        ("p.yaml", "mpc:\n  horizon_steps: 5\n  horizon_steps: 7\n",
         "p.yaml:3: key 'horizon_steps' given twice (first on line 2)"),
        ("p.yaml", "mpc: {latency_s: 0.1}\nrobot: {}\nmpc: {latency_s: 0.2}\n",
         "p.yaml:3: key 'mpc' given twice (first on line 1)"),
    ],
)  # fmt: skip
def test_a_parameter_key_given_twice_is_refused(
    tmp_path: Path, name: str, text: str, fragment: str
) -> None:
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_params(f)
    assert fragment in str(err.value)


@pytest.mark.parametrize(
    ("name", "text", "fragment"),
    [
        ("w.yaml", "walls: [[0, 0, 1, 0]]\nstart: [0, 1, 0]\nwalls: []\n",
         "w.yaml:3: key 'walls' given twice (first on line 1)"),
        ("w.yaml", "walls:\n  - [0, 0, 1, 0]\nstart: [0, 1, 0]\nstart: [0, 2, 0]\n",
         "w.yaml:4: key 'start' given twice (first on line 3)"),
        ("w.json", '{"walls": [], "start": [0, 1, 0], "start": [0, 2, 0]}',
         "w.json: key 'start' given twice"),
    ],
)  # fmt: skip
def test_a_world_key_given_twice_is_refused(
    tmp_path: Path, name: str, text: str, fragment: str
) -> None:
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(FormatError) as err:
        load_world(f)
    assert fragment in str(err.value)


def test_a_yaml_merge_key_may_still_be_overridden(tmp_path: Path) -> None:
    # A key of the mapping itself overrides one merged in with `<<`: that is YAML, not a
    # key given twice.
    f = tmp_path / "p.yaml"
    f.write_text("mpc:\n  <<: {latency_s: 0.1, horizon_steps: 5}\n  latency_s: 0.2\n")
    mpc = load_params(f).mpc
    assert (mpc.latency_s, mpc.horizon_steps) == (0.2, 5)
