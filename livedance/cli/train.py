"""``livedance train``: learn every model from a corpus and write a ``.ldm`` model file."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

from tqdm import tqdm

from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.common import output_path
from livedance.corpus import load_corpus
from livedance.data.choreonet import ChoreoNetWarning, load_performances
from livedance.errors import LivedanceError, LivedanceWarning, display_path
from livedance.learn.derive import motion_training_data
from livedance.learn.model import prepare_songs, train_model
from livedance.learn.modelfile import save_model


def register(sub):
    p = add_command(
        sub,
        "train",
        example="livedance train ../shared/data/choreonet -o models/mine.ldm",
        description=(
            "Train on a ChoreoNet-layout corpus directory: the MFCC style classifier (§5.2.1), "
            "the musical-measure HMMs H^m, the figure bigram C and the exchangeable figures X "
            "(thesis ch. 6); with motion capture in the corpus, the dance-figure HMMs H^d.  A "
            "figure without capture (ChoreoNet's waltz) gets the motion of a captured figure "
            "re-timed to one step on each of its beats; the model records which capture every "
            "figure's motion came from.\nAudio features and solved captures are cached "
            "(LIVEDANCE_CACHE, default ~/.cache/livedance; 'off' for none: docs/faults.md).  "
            "Writes a versioned, checksummed model archive."
        ),
    )
    p.add_argument("corpus", help="corpus directory (ChoreoNet layout: choreography/, music/, "
                                  "beats/)")
    p.add_argument("-o", "--output", required=True, help="output model file (.ldm)")
    p.add_argument("--jobs", type=int, default=2, help="processes for feature extraction (2)")
    p.add_argument("--no-motion", action="store_true",
                   help="skip the dance-figure motion models H^d (no capture needed)")
    p.add_argument("--force", action="store_true", help="overwrite the output file")
    p.set_defaults(func=run)
    return p


def load_training_songs(corpus: str, jobs: int, bar=None):
    """Performances of a corpus directory with their (cached) features, including music of a
    known style whose choreography does not fit it (no figures: style training only)."""
    root = Path(corpus)
    if not root.exists():
        raise LivedanceError(f"{display_path(root)}: no such file or directory")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ChoreoNetWarning)
        if root.is_dir() and (root / "choreography").is_dir():
            perfs = load_performances(root, music_only=True)
        else:  # a corpus manifest (livedance.data.manifest), or a folder holding one
            perfs = load_corpus(root, progress=False).performances
    perfs = [p for p in perfs if p.audio is not None]
    danced = sum(1 for p in perfs if p.figures)
    if danced < 2:
        raise LivedanceError(f"{corpus}: needs at least 2 performances with music, found "
                             f"{danced}")
    if bar is not None:
        bar.total = len(perfs) + bar.total
        bar.refresh()
    return prepare_songs(perfs, n_jobs=jobs, progress=(bar.update if bar else None))


def load_takes(corpus: str):
    """Figure takes and skeleton of a corpus (solved captures are cached by the corpus reader);
    and per-performer skeletons; ``({}, None, {})`` when the corpus has no motion capture."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the capture notes: the corpus reports them
        warnings.simplefilter("default", LivedanceWarning)  # cut files, damaged cache
        c = load_corpus(corpus, progress=False)
    return c.takes, c.skeleton, c.subjects


def run(args) -> int:
    if args.jobs < 1:
        raise LivedanceError(f"--jobs {args.jobs}: needs at least 1 process")
    check_distinct([("-o", args.output)], [("CORPUS", args.corpus)])
    out = output_path(args.output, args.force)
    t0 = time.time()
    with tqdm(total=7, desc="training", unit="step", leave=False) as bar:
        songs = load_training_songs(args.corpus, args.jobs, bar)
        t_feat = time.time() - t0
        feats = trajs = sources = None
        takes: dict = {}
        hd_fps = 0.0
        if not args.no_motion:
            takes, skeleton, subjects = load_takes(args.corpus)
            if takes:  # figures without capture are derived from the capture there is
                feats, trajs, hd_fps, sources, report = motion_training_data(
                    takes, skeleton, subjects, [s.perf for s in songs])
        bar.update(1)
        t_motion = time.time() - t0 - t_feat

        def tick(name):
            bar.set_postfix_str(name)
            bar.update(1)

        model = train_model(songs, dance_features=feats, dance_trajectories=trajs,
                            progress=tick, n_jobs=args.jobs, dance_sources=sources)
        model.info["train_seconds"] = round(time.time() - t0, 2)
        model.info["hd_frames_per_beat"] = hd_fps
        if sources:
            model.info["motion_derivation"] = report
        if not args.no_motion and takes:
            model.info["skeleton"] = skeleton.to_dict()
        size = save_model(model, out)
        bar.update(1)
    n_fig = len(model.measure.labels_)
    n_hd = len(model.dance.labels_) if model.dance is not None else 0
    kinds = [model.motion_kind(lab) for lab in (model.dance.labels_ if n_hd else [])]
    derived = {lab.split("-")[0] for lab, k in zip(model.dance.labels_ if n_hd else [], kinds)
               if k == "derived"}
    extra = len(model.info.get("style_only_songs", []))
    pieces = f"{model.info['n_songs']} pieces" + (f" (+{extra} music-only for style)"
                                                    if extra else "")
    der = (f", {kinds.count('derived')} of them derived from other figures' capture "
           f"({', '.join(sorted(derived))})") if derived else ""
    print(f"{out}: {pieces}, {len(model.style.styles_)} styles, {n_fig} figures "
          f"({n_hd} with motion models{der}); {size / 1e6:.2f} MB; {time.time() - t0:.1f} s "
          f"({t_feat:.1f} s audio features, {t_motion:.1f} s motion)")
    return 0
