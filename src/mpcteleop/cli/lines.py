"""``mpcteleop lines``: extract line segments (explaining, or Table 5.3) from a log, map or trace.

``mpcteleop lines FILE [--sonar-like] [--extractor E] [--out DIR] [--max-scans N]``, FILE

* a CARMEN log (``.log`` or ``.log.gz``): every beam of every scan, or with ``--sonar-like``
  the beams nearest the 8 P3-DX sonar headings cut at 1.7 m (the thesis's setting);
* a MobileSim map (``.map``): its DATA points, with its LINES as ground truth; a map without
  DATA points is sampled along its LINES every ``--line-step`` metres instead;
* a saved trace (a folder holding ``trace.npz``, or the ``.npz`` itself): its
  ``sonar_points`` (M, 8, 2), with ``walls`` (W, 4) as ground truth when present.

Points are fed to the extractor frame by frame (a scan, a sweep): by default ``explaining``
(:mod:`mpcteleop.mapping.segments`: an echo a segment explains joins it, collinear
overlaps merge; told the beam origins of a trace), or ``--extractor thesis`` (Table 5.3 as
printed, the loop's under both presets). This is the command's own default, not the loop's
``[mapper] extractor``: on real logs Table 5.3 stacks near-copies of each wall. The other
``[mapper]`` settings of ``--params`` apply. The old name ``default`` is refused.
The segments are in the frame of the points: a CARMEN log's and a thesis-placement trace's
points are placed by (4.15) (E13), a sensor-placement trace's from the transducers;
``metrics.json`` and the plot's title say which, and the plot's legend carries the quality
figures. Writes ``segments.json``
(a list of ``{x1, y1, x2, y2}`` in metres, world frame), ``metrics.json`` and
``segments.png`` into ``--out``, and prints the metrics: ground-truth precision and recall
when there are walls, and otherwise the online consistency (the share of each sampled
frame's points already within 5 cm of the segments found before it; see
:mod:`mpcteleop.report.segment_quality`). Exit status 0, or 2 for bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .._input import read_npz
from ..errors import FormatError
from ..geometry import FloatArray
from ..outputs import json_text, output_dir
from ..params import MapperParams, renamed_choice
from .args import add_force_option, add_params_options, params_from_args, positive_int

__all__ = ["DEFAULT_EXTRACTOR", "EXTRACTORS", "MIN_LINE_STEP_M", "add_lines_parser", "run_lines"]

EXTRACTORS = ("explaining", "thesis")
DEFAULT_EXTRACTOR = "explaining"  # the command's, not the loop's (module notes)

_CONSISTENCY_FRAMES = 200  # frames sampled for the online consistency
# MobileSim maps are written in whole millimetres, so samples closer than 1 mm add nothing
# the map holds (and the Hough cells are 4 cm); 1e-7 m would ask for 10^7 points per metre.
MIN_LINE_STEP_M = 0.001


def _line_step(text: str) -> float:
    """``--line-step``: a finite sampling step of at least :data:`MIN_LINE_STEP_M` [m]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of metres, got {text!r}") from None
    if not (np.isfinite(value) and value >= MIN_LINE_STEP_M):
        raise argparse.ArgumentTypeError(
            f"must be a finite step of at least {MIN_LINE_STEP_M} m (the 1 mm resolution "
            f"of a MobileSim map), got {text!r}"
        )
    return value


def _extractor(text: str) -> str:
    """``--extractor``: 'explaining' or 'thesis'; the old name 'default' names the new one."""
    renamed = renamed_choice("extractor", text)
    if renamed is not None:
        raise argparse.ArgumentTypeError(renamed)
    if text not in EXTRACTORS:
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(EXTRACTORS)}, got {text!r}")
    return text


def _add_arguments(p: argparse.ArgumentParser) -> None:
    add = p.add_argument
    add("file", type=Path, help="CARMEN .log/.log.gz, MobileSim .map, or trace")
    add("--sonar-like", action="store_true",
        help="CARMEN logs: keep the beams nearest the 8 sonar headings, cut at 1.7 m")  # fmt: skip
    add("--out", type=Path, default=Path("lines_out"), help="output folder (default: lines_out)")
    add_force_option(p, "output folder at --out")
    add("--max-scans", type=positive_int, default=None, metavar="N",
        help="use only the first N scans or sweeps")  # fmt: skip
    add("--clear-explained", action="store_true",
        help="with --extractor thesis: also clear the cells a new segment explains "
             "(not the thesis's rule)")  # fmt: skip
    add("--extractor", type=_extractor, default=DEFAULT_EXTRACTOR, metavar="{explaining,thesis}",
        help="explaining (the default): an echo a segment explains joins it, collinear "
             "overlaps merge (mapping/segments.py); thesis: Table 5.3 as printed")  # fmt: skip
    add("--line-step", type=_line_step, default=0.02, metavar="M",
        help="sampling step along LINES of a map without DATA [m] (default 0.02, "
             f"at least {MIN_LINE_STEP_M})")  # fmt: skip
    add("--no-plot", action="store_true", help="do not write segments.png")
    add_params_options(p)  # the mapper's settings are [mapper]


def add_lines_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``lines`` subcommand on an ``argparse`` subparsers object."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "lines", help="extract line segments (explaining, or Table 5.3) from a log, map or trace",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )  # fmt: skip
    _add_arguments(p)
    p.set_defaults(func=run_lines)
    return p


def _sample_lines(lines: FloatArray, step: float) -> FloatArray:
    pts = []
    for x1, y1, x2, y2 in lines:
        n = max(2, int(np.ceil(np.hypot(x2 - x1, y2 - y1) / step)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        pts.append(np.array([x1, y1]) + t * np.array([x2 - x1, y2 - y1]))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def _load(args: argparse.Namespace) -> tuple[FloatArray, FloatArray | None, str]:
    """Frames (F, n, 2) of world points [m] (NaN no echo), walls (W, 4) or None, a label."""
    path: Path = args.file
    name = path.name.lower()
    if path.is_dir() or name.endswith(".npz"):
        f = path / "trace.npz" if path.is_dir() else path
        if not f.is_file():
            raise FormatError(f, None, "no such trace file")
        z = read_npz(f)
        if "sonar_points" not in z:
            raise FormatError(f, None, "the trace has no 'sonar_points' array")
        frames = np.asarray(z["sonar_points"], dtype=float)
        walls = z.get("walls")
        if walls is not None:
            if walls.ndim != 2 or walls.shape[1] != 4:
                raise FormatError(f, None, f"'walls' must be (W, 4), got {walls.shape}")
            walls = np.asarray(walls, dtype=float)
        if frames.ndim != 3 or frames.shape[2] != 2:
            raise FormatError(f, None, f"'sonar_points' must be (M, n, 2), got {frames.shape}")
        return frames[: args.max_scans], walls, "trace"
    if name.endswith(".map"):
        from ..io.mobilesim import read_map

        m = read_map(path)
        pts = m.points
        label = "map DATA points"
        if pts.shape[0] == 0:
            print(f"{path}: no DATA points; sampling LINES every {args.line_step} m",
                  file=sys.stderr)  # fmt: skip
            pts, label = _sample_lines(m.lines, args.line_step), "map LINES samples"
        return pts[None, :, :], m.lines, label
    if name.endswith((".log", ".log.gz", ".gz", ".clf")):
        from ..io.carmen import read_log, scan_points, sonar_like

        scans = read_log(path, max_scans=args.max_scans).scans
        if len(scans) == 0:
            raise FormatError(path, None, "no laser scans in the log")
        if args.sonar_like:
            return sonar_like(scans).points, None, "CARMEN log, sonar-like"
        return scan_points(scans), None, "CARMEN log, full scans"
    raise FormatError(path, None, "unknown input type (use .log, .log.gz, .map, .npz or a folder)")


def _placement(args: argparse.Namespace, label: str) -> tuple[str, FloatArray | None]:
    """Where the echoes are placed (E13), and for a trace the beam origins (M, n, 2)."""
    if label != "trace":
        where = "map points" if label.startswith("map") else "scan pose + range (4.15)"
        return where, None
    path: Path = args.file
    folder = path if path.is_dir() else path.parent
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
        sonar = manifest["params"]["sonar"]
        mode: Literal["thesis", "sensor"] = "sensor" if sonar["mode"] == "sensor" else "thesis"
        with np.load(folder / "trace.npz", allow_pickle=False) as z:
            t, x_s, sonar_t = z["t"], z["x_s"], z["sonar_t"]
    except (OSError, KeyError, ValueError, TypeError):
        return "unknown placement (no manifest)", None
    from ..sonar import transducer_poses, world_points

    units = transducer_poses([tuple(u) for u in sonar["units"]])
    idx = np.clip(np.searchsorted(t, sonar_t - 1e-9), 0, t.shape[0] - 1)
    origins = np.stack([world_points(x_s[i], np.zeros(units.shape[0]), units, mode) for i in idx])
    where = ("thesis placement: echoes from the robot centre (4.15), E13" if mode == "thesis"
             else "sensor placement: echoes from the transducers (world frame)")  # fmt: skip
    return where, origins[: args.max_scans]


def _legend(m: dict[str, Any]) -> str:
    """The quality figures of the metrics, one a line, for the plot's legend."""
    text = f"{m['segments']} segments, {m['total_length_m']:.1f} m"
    names = {"near_duplicates": "near-duplicates", "consistency_online": "consistency (online)",
             "precision_length": "precision (length, 5 cm)", "recall": "recall"}  # fmt: skip
    for key, name in names.items():
        if m.get(key) is not None:
            text += f"\n{name} {m[key]:.2f}"
    return text


def _plot(out: Path, pts: FloatArray, segs: FloatArray, walls: FloatArray | None,
          title: str = "", legend: str = "") -> None:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(9, 7))
    if pts.shape[0] > 200_000:
        pts = pts[:: pts.shape[0] // 200_000 + 1]
    ax.plot(pts[:, 0], pts[:, 1], ",", color="0.6", label="points")
    if walls is not None and walls.shape[0]:
        ax.add_collection(LineCollection(list(walls.reshape(-1, 2, 2)), colors="k", linewidths=0.5,
                                         label="walls (ground truth)"))  # fmt: skip
    colours = plt.get_cmap("tab10")(np.arange(segs.shape[0]) % 10)
    ax.add_collection(LineCollection(list(segs.reshape(-1, 2, 2)), colors=colours, linewidths=1.5,
                                     label=legend or "segments"))  # fmt: skip
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{segs.shape[0]} segments", fontsize=9)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)


def run_lines(args: argparse.Namespace) -> int:
    """Run ``mpcteleop lines`` with parsed arguments; returns the exit status."""
    params = params_from_args(args)
    with output_dir(args.out, option="--out", force=args.force, kind="segments") as tmp:
        frames, walls, label = _load(args)
        segs, metrics = _extract(frames, walls, label, args, params.mapper)
        rows = [dict(zip(("x1", "y1", "x2", "y2"), map(float, s), strict=True)) for s in segs]
        (tmp / "segments.json").write_text(json_text(rows, indent=1), encoding="utf-8")
        (tmp / "metrics.json").write_text(json_text(metrics, indent=1), encoding="utf-8")
        if not args.no_plot:
            pts = frames.reshape(-1, 2)
            title = f"{label}; extractor {metrics['extractor']}; {metrics['placement']}"
            _plot(tmp / "segments.png", pts[np.isfinite(pts).all(axis=1)], segs, walls, title,
                  _legend(metrics))  # fmt: skip
    for key, value in metrics.items():
        print(f"{key}: {value:.4g}" if isinstance(value, float) else f"{key}: {value}")
    return 0


def _extract(
    frames: FloatArray,
    walls: FloatArray | None,
    label: str,
    args: argparse.Namespace,
    mapper_params: MapperParams,
) -> tuple[FloatArray, dict[str, Any]]:
    """Feed the frames to the extractor; the segments (L, 4) and the metrics."""
    from tqdm import tqdm

    from ..mapping.hough import HoughMapper
    from ..mapping.segments import SegmentExtractor
    from ..report.segment_quality import (
        consistency,
        evaluate_against_walls,
        length_scores,
        near_duplicate_share,
    )

    mapper_params = dataclasses.replace(mapper_params, extractor=args.extractor)
    placement, origins = _placement(args, label)
    mapper: HoughMapper | SegmentExtractor
    if mapper_params.extractor == "explaining":
        sonar = label == "trace"  # a trace holds sonar sweeps: 30 degree cones (SonarParams)
        mapper = SegmentExtractor(mapper_params, beam_width_deg=30.0 if sonar else 0.0,
                                  max_incidence_deg=60.0 if sonar else 90.0)  # fmt: skip
    else:
        mapper = HoughMapper(mapper_params, clear_explained=args.clear_explained)
    stride = max(1, frames.shape[0] // _CONSISTENCY_FRAMES)
    hits = total = 0
    t_map = 0.0
    long_input = frames.shape[0] >= 100
    bar = tqdm(range(frames.shape[0]), desc="frames", file=sys.stderr, disable=not long_input,
               mininterval=0.5)  # fmt: skip
    for k in bar:
        f = frames[k]
        if k > 0 and k % stride == 0 and mapper.n_segments:
            c = consistency(mapper.segments(), f)
            n = int(np.isfinite(f).all(axis=1).sum())
            if c is not None:
                hits, total = hits + round(c * n), total + n
        t0 = time.perf_counter()
        if isinstance(mapper, SegmentExtractor):
            mapper.add_points(f, None if origins is None else origins[k])
        else:
            mapper.add_points(f)
        t_map += time.perf_counter() - t0
    segs = mapper.segments()
    hough = isinstance(mapper, HoughMapper)
    pts = frames.reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    metrics: dict[str, Any] = {
        "input": str(args.file),
        "kind": label,
        "frames": int(frames.shape[0]),
        "points": int(pts.shape[0]),
        "segments": int(segs.shape[0]),
        "extractor": mapper_params.extractor + ("+clear" if hough and args.clear_explained else ""),
        "placement": placement,
        "total_length_m": float(np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).sum()),
        "near_duplicates": near_duplicate_share(segs),
        "points_per_s": pts.shape[0] / t_map if t_map > 0 else None,
    }
    if isinstance(mapper, HoughMapper):
        metrics.update(points_discarded_line1=mapper.n_discarded, points_voted=mapper.n_voted)
    else:
        metrics.update(points_explained=mapper.n_explained, points_buffered=mapper.n_buffered)
    if total:
        metrics["consistency_online"] = hits / total
    if walls is not None:
        q = evaluate_against_walls(segs, walls, pts)
        metrics.update({k: v for k, v in q.to_dict().items() if k != "n_segments"})
        metrics["precision_length"] = length_scores(segs, walls).precision
    return segs, metrics
