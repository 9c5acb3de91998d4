"""Helpers shared by the sub-commands: output paths, plotting backend, progress."""

from __future__ import annotations

import os
from pathlib import Path

from livedance.errors import LivedanceError, check_output_path
from livedance.learn.decode import SCENARIOS


def output_path(path: str | os.PathLike, force: bool) -> Path:
    """Validate an output file name (refuses to overwrite without ``--force``)."""
    return check_output_path(path, force=force)


def fresh_path(stem: str, suffix: str, directory: str | os.PathLike = ".") -> Path:
    """``stem.suffix`` in ``directory``, or ``stem-1.suffix``, ``stem-2.suffix``… if taken."""
    d = Path(directory)
    p = d / f"{stem}{suffix}"
    i = 1
    while p.exists():
        p = d / f"{stem}-{i}{suffix}"
        i += 1
    return p


def plots_dir(arg: str | None) -> Path | None:
    """``--plots DIR``: the directory (created), or ``None``; refuses a path that is a file."""
    if not arg:
        return None
    d = Path(arg)
    if d.exists() and not d.is_dir():
        raise LivedanceError(f"{d}: exists and is not a directory")
    d.mkdir(parents=True, exist_ok=True)
    return d


def add_sink_arguments(p, bvh_help: str = "record the motion as BVH") -> None:
    """The streaming sinks' options shared by ``play`` and ``live``: ``--osc`` (repeatable),
    ``--osc-prefix``, ``--vmc`` (repeatable), ``--bvh``, ``--force``, ``--window``."""
    p.add_argument("--osc", action="append", metavar="HOST:PORT", default=[],
                   help="send OSC bundles to HOST:PORT (repeatable)")
    p.add_argument("--osc-prefix", default="/livedance", help="OSC address prefix (/livedance)")
    p.add_argument("--vmc", action="append", metavar="HOST[:PORT]", default=[],
                   help="send the VMC protocol to HOST:PORT (port 39539 if omitted; repeatable)")
    p.add_argument("--bvh", help=bvh_help)
    p.add_argument("--force", action="store_true", help="overwrite the BVH file")
    p.add_argument("--window", action="store_true", help="show the mannequin in a window")


def check_motion_args(args, max_fps: float) -> None:
    """The span, frame rate and variation options of ``render``/``play``: one-line errors."""
    if args.start < 0 or (args.duration is not None and args.duration <= 0):
        raise LivedanceError("--start must be >= 0 and --duration > 0")
    if not 10 <= args.fps <= max_fps:
        raise LivedanceError(f"--fps must be between 10 and {max_fps:g}")
    if args.variation < 0:
        raise LivedanceError("--variation must be >= 0")


def add_dance_arguments(p) -> None:
    """The dance options shared by ``render``, ``play`` and ``live``: ``--model``, ``--style``,
    ``--scenario``, ``--seed``, ``--method``, ``--variation``."""
    p.add_argument("--model", help="model file (default: models/default.ldm)")
    p.add_argument("--style", help="force a style code (C, R, T) instead of classifying")
    p.add_argument("--scenario", choices=SCENARIOS, default="best", help="synthesis scenario")
    p.add_argument("--seed", type=int, default=0, help="random seed (figures and variation)")
    p.add_argument("--method", choices=["mlpg", "thesis"], default="mlpg",
                   help="motion generation: MLPG (default) or the thesis' sampler (§6.3.2)")
    p.add_argument("--variation", type=float, default=0.5,
                   help="random variation of the figures (0 = the mean performance; 0.5)")
