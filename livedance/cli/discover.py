"""``livedance discover``: unsupervised music and dance patterns and their co-occurrence
(thesis ch. 4)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

from livedance.cli import add_command
from livedance.cli.checks import check_distinct, removed_if_unused
from livedance.cli.common import output_path, plots_dir
from livedance.corpus import load_corpus
from livedance.errors import LivedanceError, LivedanceWarning, atomic_write_bytes
from livedance.learn import discovery as dsc
from livedance.learn.discovery import PAIRS, pattern_names
from livedance.plots import pyplot, save_figure


def register(sub):
    p = add_command(
        sub,
        "discover",
        example="livedance discover ../shared/data/choreonet --style C --parts --json c.json "
                "--plots c_plots",
        description=(
            "Thesis ch. 4: per style, the expert choreographies danced with their capture "
            "takes on the music's beats give a motion stream (3D joint displacements) and a "
            "music stream (MFCC) on one frame grid.  A parallel left-to-right HMM per stream, "
            "trained without labels, cuts it into recurrent patterns; the number of patterns "
            "M is where the normalised fitness measures alpha and beta cross (Fig. 4.1).  "
            "Prints the alpha/beta sweep, how the patterns match the expert's figures "
            "(against chance) and the co-occurrence tables (Tables 4.1-4.6) with a "
            "circular-shift test."
        ),
    )
    p.add_argument("corpus", help="corpus directory: ChoreoNet layout with raw_c3d/, or a "
                                  "corpus manifest with capture takes (docs/corpus.md)")
    p.add_argument("--style", action="append", metavar="C",
                   help="style(s) to analyse (repeatable; default: every style with capture)")
    p.add_argument("--parts", action="store_true",
                   help="also the arms and legs as separate streams (the thesis' second case)")
    p.add_argument("--branches", default="2-8", metavar="M|LO-HI",
                   help="number of patterns M, or the range to choose it from (2-8)")
    p.add_argument("--fps", type=float, default=25.0, help="frame rate of the streams (25)")
    p.add_argument("--shifts", type=int, default=200,
                   help="circular shifts for the co-occurrence chance level (200)")
    p.add_argument("--seed", type=int, default=0, help="seed (0)")
    p.add_argument("--json", metavar="FILE", help="write every figure and each piece's "
                                                  "segments (s) as JSON")
    p.add_argument("--plots", metavar="DIR", help="write the alpha/beta curves (Fig. 4.1) and "
                                                   "co-occurrence matrices as PNGs")
    p.add_argument("--force", action="store_true", help="overwrite output files")
    p.set_defaults(func=run)
    return p


def parse_branches(text: str) -> range:
    try:
        if "-" in text:
            lo, hi = (int(v) for v in text.split("-", 1))
        else:
            lo = hi = int(text)
    except ValueError as exc:
        raise LivedanceError(f"--branches {text}: give a number (5) or a range (2-8)") from exc
    if not 1 <= lo <= hi <= 30:
        raise LivedanceError(f"--branches {text}: needs 1 <= LO <= HI <= 30")
    return range(lo, hi + 1)


def run(args) -> int:
    with removed_if_unused(args.plots):
        return _run(args)


def _run(args) -> int:
    cand = parse_branches(args.branches)
    if not 5.0 <= args.fps <= 100.0:
        raise LivedanceError("--fps must be between 5 and 100")
    if args.shifts < 1:
        raise LivedanceError("--shifts must be at least 1")
    check_distinct([("--json", args.json)], [("CORPUS", args.corpus)])
    js = output_path(args.json, args.force) if args.json else None
    plots = plots_dir(args.plots)
    root = Path(args.corpus)
    if not root.is_dir():
        raise LivedanceError(f"{root}: not a directory")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the capture notes: the corpus reports them
        warnings.simplefilter("default", LivedanceWarning)  # cut files, damaged cache
        corpus = load_corpus(root, progress=False)
        with tqdm(desc="streams", unit="piece", leave=False, disable=None) as bar:
            pieces = dsc.corpus_pieces(corpus, args.style, args.fps, progress=bar.update)
    if args.style:
        unknown = sorted(set(args.style) - set(pieces))
        if unknown:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the capture notes: the corpus reports them
                warnings.simplefilter("default", LivedanceWarning)  # cut files, damaged cache
                have = sorted(dsc.corpus_pieces(corpus, None, args.fps))
            raise LivedanceError(f"--style {', '.join(unknown)}: no danced piece with music and "
                                 f"capture of that style (have: {', '.join(have) or 'none'})")
    if not pieces:
        raise LivedanceError(f"{root}: no danced piece has both music and capture takes")
    streams = ["motion", "music"] + (list(dsc.BODY_PARTS) if args.parts else [])
    if plots:  # refuse to overwrite before minutes of fitting, not after
        names = plot_names(sorted(pieces), streams, plots)
        check_distinct([("--json", args.json)] + [("--plots", n) for n in names])
        for n in names:
            output_path(n, args.force)
    results = {}
    total = len(pieces) * len(streams) * len(cand)
    with tqdm(total=total, desc="fitting", unit="model", leave=False, disable=None) as bar:
        for st in sorted(pieces):
            results[st] = dsc.analyse(pieces[st], streams, cand, n_shifts=args.shifts,
                                      seed=args.seed, progress=lambda s, m: bar.update(1))
    for r in results.values():
        r.pop("_models")  # fitted models: not part of the report
    print(dsc.format_report(results), end="")
    if js:
        atomic_write_bytes(js, (json.dumps(results, indent=1) + "\n").encode())
        print(f"wrote {js}")
    if plots:
        written = write_plots(results, plots, args.force)
        print(f"wrote {len(written)} plots to {plots}")
    return 0


def plot_names(styles: list[str], streams: list[str], out: Path) -> list[Path]:
    """The PNGs :func:`write_plots` writes for these styles and streams."""
    names = [out / f"{st}_fitness.png" for st in styles]
    names += [out / f"{st}_{a}_x_{b}.png" for st in styles for a, b in PAIRS
              if a in streams and b in streams]
    return names


def write_plots(results: dict, out: Path, force: bool) -> list[Path]:
    """Fig. 4.1-style alpha/beta curves per style and stream, and co-occurrence heat maps."""
    plt = pyplot()
    names = plot_names(list(results), list(next(iter(results.values()))["streams"]), out)
    for n in names:
        output_path(n, force)
    for st, r in results.items():
        k = len(r["streams"])
        fig, axes = plt.subplots(1, k, figsize=(3.6 * k, 3.0), squeeze=False)
        for ax, (name, s) in zip(axes[0], r["streams"].items(), strict=True):
            ax.plot(s["candidates"], dsc.min_max_normalise(np.array(s["alpha"])), "o-",
                    label="alpha")
            ax.plot(s["candidates"], dsc.min_max_normalise(np.array(s["beta"])), "s-",
                    label="beta")
            ax.axvline(s["branches"], color="0.6", ls="--")
            ax.set_title(f"{st} {name}: M = {s['branches']}")
            ax.set_xlabel("M (patterns)")
            ax.legend(fontsize=8)
        save_figure(fig, out / f"{st}_fitness.png")
        for p in r["pairs"]:
            P = np.array(p["row_percent"])
            fig, ax = plt.subplots(figsize=(1.0 + 0.6 * P.shape[1], 0.8 + 0.5 * P.shape[0]))
            ax.imshow(P, cmap="viridis", vmin=0, vmax=100)
            ax.set_xticks(range(P.shape[1]), pattern_names(p["cols"], P.shape[1]))
            ax.set_yticks(range(P.shape[0]), pattern_names(p["rows"], P.shape[0]))
            for (i, j), v in np.ndenumerate(P):
                ax.text(j, i, f"{v:.0f}", ha="center", va="center",
                        color="w" if v < 60 else "k", fontsize=8)
            ax.set_title(f"{st}: MI {p['mi']:.3f} bits (p {p['p']:.3f})", fontsize=9)
            save_figure(fig, out / f"{st}_{p['rows']}_x_{p['cols']}.png")
    return names
