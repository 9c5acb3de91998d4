"""``livedance train``: learn every model from a corpus and write a ``.ldm`` model file."""

from __future__ import annotations

import time

from livedance.cli import add_command
from livedance.cli.common import output_path


def register(sub):
    p = add_command(
        sub,
        "train",
        help="train the style classifier, figure, choreography and exchangeable-figure models",
        example="livedance train ../shared/data/choreonet -o models/mine.ldm",
        description=(
            "Train on a ChoreoNet-layout corpus directory: the MFCC style classifier (§5.2.1), "
            "the musical-measure HMMs H^m, the figure bigram C and the exchangeable figures X "
            "(thesis ch. 6).\nAudio features are cached (LIVEDANCE_CACHE, default "
            "~/.cache/livedance/features).  Writes a versioned, checksummed model archive."
        ),
    )
    p.add_argument("corpus", help="corpus directory (ChoreoNet layout: choreography/, music/, "
                                  "beats/)")
    p.add_argument("-o", "--output", required=True, help="output model file (.ldm)")
    p.add_argument("--jobs", type=int, default=2, help="processes for feature extraction (2)")
    p.add_argument("--force", action="store_true", help="overwrite the output file")
    p.set_defaults(func=run)
    return p


def load_training_songs(corpus: str, jobs: int, bar=None):
    """Performances of a corpus directory with their (cached) features."""
    import warnings

    from livedance.data.choreonet import ChoreoNetWarning, load_performances
    from livedance.errors import LivedanceError
    from livedance.learn.model import prepare_songs

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ChoreoNetWarning)
        perfs = load_performances(corpus)
    perfs = [p for p in perfs if p.audio is not None and p.figures]
    if len(perfs) < 2:
        raise LivedanceError(f"{corpus}: needs at least 2 performances with music, found "
                             f"{len(perfs)}")
    if bar is not None:
        bar.total = len(perfs) + bar.total
        bar.refresh()
    return prepare_songs(perfs, n_jobs=jobs, progress=(bar.update if bar else None))


def run(args) -> int:
    from tqdm import tqdm

    from livedance.learn.model import train_model
    from livedance.learn.modelfile import save_model

    out = output_path(args.output, args.force)
    t0 = time.time()
    with tqdm(total=5, desc="training", unit="step", leave=False) as bar:
        songs = load_training_songs(args.corpus, args.jobs, bar)
        t_feat = time.time() - t0

        def tick(name):
            bar.set_postfix_str(name)
            bar.update(1)

        model = train_model(songs, progress=tick)
        model.info["train_seconds"] = round(time.time() - t0, 2)
        size = save_model(model, out)
        bar.update(1)
    n_fig = len(model.measure.labels_)
    print(f"{out}: {len(songs)} pieces, {len(model.style.styles_)} styles, {n_fig} figures; "
          f"{size / 1e6:.2f} MB; {time.time() - t0:.1f} s ({t_feat:.1f} s audio features)")
    return 0
