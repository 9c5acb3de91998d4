"""``livedance demo``: the main job on an embedded default (nothing is downloaded)."""

from __future__ import annotations

from pathlib import Path

from livedance.cli import add_command
from livedance.cli.common import fresh_path, output_path


def register(sub):
    p = add_command(
        sub,
        "demo",
        help="make a tune, analyse it and write the result (no downloads needed)",
        example="livedance demo            # writes ./livedance-demo.png",
        description=(
            "Synthesise a short dance tune with the package itself, analyse it (MFCC and CSCC "
            "features, the beat grid it was made with) and write a picture of the analysis.\n"
            "Never overwrites: picks livedance-demo-1.png etc. if the name is taken, unless -o "
            "is given (then --force is needed to overwrite)."
        ),
    )
    p.add_argument("-o", "--output", help="output PNG (default: ./livedance-demo.png)")
    p.add_argument("--bpm", type=float, default=120.0, help="tempo of the tune (120)")
    p.add_argument("--meter", type=int, choices=[3, 4], default=4, help="beats per bar (4)")
    p.add_argument("--force", action="store_true", help="overwrite the -o file if it exists")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import numpy as np

    from livedance.audio.features import CSCC, MFCC
    from livedance.audio.synth import make_tune
    from livedance.cli.common import pyplot
    from livedance.errors import LivedanceError, atomic_output

    if not 40 <= args.bpm <= 240:
        raise LivedanceError(f"--bpm {args.bpm:g}: choose a tempo between 40 and 240")
    out = output_path(args.output, args.force) if args.output else fresh_path("livedance-demo",
                                                                              ".png")
    tune = make_tune(bpm=args.bpm, meter=args.meter, bars=8, sr=22050, seed=1)
    mf, cs = MFCC(tune.sr), CSCC(tune.sr)
    M, C = mf.process(tune.y), cs.process(tune.y)

    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), dpi=100, sharex=True)
    t = np.arange(len(tune.y)) / tune.sr
    axes[0].plot(t, tune.y, lw=0.3, color="0.3")
    for b, pos in zip(tune.beats, tune.beat_in_bar):
        axes[0].axvline(b, color="crimson" if pos == 1 else "0.6", lw=1.4 if pos == 1 else 0.6)
    axes[0].set_title(f"tune at {args.bpm:g} BPM in {args.meter}/4: beats (grey), bar lines (red)")
    z = M[:, :13].T
    z = (z - z.mean(1, keepdims=True)) / (z.std(1, keepdims=True) + 1e-9)
    axes[1].imshow(z, aspect="auto", origin="lower", cmap="magma",
                   extent=(0, len(M) / mf.fps, -0.5, 12.5))
    axes[1].set_title("MFCC (12 cepstra + log energy, z-scored)")
    axes[2].imshow(C[:, :12].T, aspect="auto", origin="lower", cmap="magma",
                   extent=(0, len(C) / cs.fps, -0.5, 11.5))
    axes[2].set_yticks(range(12), list("C.D.EF.G.A.B"))
    axes[2].set_title("CSCC chroma (C..B): the chord changes on every bar line")
    axes[2].set_xlabel("time (s)")
    fig.tight_layout()
    with atomic_output(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    print(f"demo: analysed a {len(tune.y) / tune.sr:.1f} s tune "
          f"({len(tune.beats)} beats, {len(M)} MFCC frames); picture written to {Path(out)}")
    return 0
