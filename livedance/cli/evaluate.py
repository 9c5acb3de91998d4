"""``livedance evaluate``: cross-validated objective evaluation of the choreographies (§6.4)."""

from __future__ import annotations

import json

from tqdm import tqdm

from livedance.cli import add_command
from livedance.cli.checks import check_distinct, removed_if_unused
from livedance.cli.common import output_path, plots_dir
from livedance.cli.train import load_training_songs
from livedance.errors import LivedanceError, atomic_write_bytes
from livedance.learn import evaluation as ev


def register(sub):
    p = add_command(
        sub,
        "evaluate",
        example="livedance evaluate ../shared/data/choreonet --folds 5 --json cv.json "
                "--plots cv_plots",
        description=(
            "Split the pieces into folds, train on the others, choreograph each held-out piece "
            "with the five scenarios and score every measure against the expert's figure: "
            "L0 exact, L1 exchangeable, L2 same piece, L3 no match (penalty 0-3; thesis "
            "§6.4.1).  Also style accuracy and confusion."
        ),
    )
    p.add_argument("corpus", help="corpus directory (ChoreoNet layout)")
    p.add_argument("--folds", type=int, default=5, help="number of folds (5)")
    p.add_argument("--seed", type=int, default=0, help="fold shuffling and scenario seed (0)")
    p.add_argument("--json", metavar="FILE", help="write the full results as JSON")
    p.add_argument("--plots", metavar="DIR", help="write the L0-L3 confusion (Fig. 6.5), level "
                                                   "histogram (Fig. 6.6) and style confusion PNGs")
    p.add_argument("--oracle-style", action="store_true",
                   help="choreograph with the true style (isolates the figure models)")
    p.add_argument("--segmentation", choices=["free", "reference"], default="free",
                   help="free: decode figure boundaries on the beat lattice (default); "
                        "reference: the expert's boundaries are given (the thesis' setting)")
    p.add_argument("--lookahead", type=int, metavar="BEATS",
                   help="decode as the live engine does: figure by figure, each from the music "
                        "up to BEATS beats after its start (negative: decided that many beats "
                        "before it; the live engine uses -3; default: the whole song)")
    p.add_argument("--jobs", type=int, default=2, help="processes for features and training (2)")
    p.add_argument("--force", action="store_true", help="overwrite output files")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    with removed_if_unused(args.plots):
        return _run(args)


def _run(args) -> int:
    if args.folds < 2:
        raise LivedanceError("--folds must be at least 2")
    if args.jobs < 1:
        raise LivedanceError(f"--jobs {args.jobs}: needs at least 1 process")
    if args.lookahead is not None and args.lookahead < -64:
        raise LivedanceError("--lookahead must be >= -64 beats")
    if args.lookahead is not None and args.segmentation == "reference":
        raise LivedanceError("--lookahead decodes the figure boundaries too; it cannot be "
                             "combined with --segmentation reference")
    names = [f"confusion_{s}.png" for s in ("best", "exchangeable")]
    names += ["levels.png", "style_confusion.png"]
    if args.plots:
        check_distinct([("--json", args.json)] + [("--plots", f"{args.plots}/{n}")
                                                  for n in names], [("CORPUS", args.corpus)])
    check_distinct([("--json", args.json)], [("CORPUS", args.corpus)])
    js = output_path(args.json, args.force) if args.json else None
    plots = plots_dir(args.plots)
    if plots:
        for n in names:
            output_path(plots / n, args.force)
    with tqdm(total=args.folds, desc="evaluating", unit="fold", leave=False) as bar:
        songs = load_training_songs(args.corpus, args.jobs, bar)
        res = ev.cross_validate(songs, args.folds, args.seed, progress=lambda k: bar.update(1),
                                oracle_style=args.oracle_style, n_jobs=args.jobs,
                                segmentation=args.segmentation, lookahead=args.lookahead)
    pairs = res.pop("_pairs")
    print(ev.format_report(res))
    if js:
        atomic_write_bytes(js, (json.dumps(res, indent=1) + "\n").encode())
        print(f"{js}: results written")
    if plots:
        for sc in ("best", "exchangeable"):
            ev.plot_confusion(pairs[sc], f"{sc} path: reference vs synthesised figures "
                              "(cf. thesis Fig. 6.5)", plots / f"confusion_{sc}.png")
        ev.plot_levels(res, plots / "levels.png")
        ev.plot_style_confusion(res, plots / "style_confusion.png")
        print(f"{plots}: confusion_best.png, confusion_exchangeable.png, levels.png, "
              f"style_confusion.png")
    return 0
