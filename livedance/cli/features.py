"""``livedance features``: MFCC or CSCC frames of an audio file."""

from __future__ import annotations

import io

import numpy as np

from livedance.audio.features import CSCC, MFCC
from livedance.audio.io import load_audio
from livedance.cli import add_command
from livedance.cli.checks import check_distinct, check_range
from livedance.cli.common import output_path
from livedance.errors import LivedanceError, atomic_write_bytes, check_readable_file, display_path
from livedance.plots import pyplot, save_figure


def register(sub):
    p = add_command(
        sub,
        "features",
        example="livedance features song.mp3 --kind cscc -o song_cscc.npy --plot song_cscc.png",
        description=(
            "Extract the thesis' frame features (10 ms hop): MFCC = 12 cepstra + log energy with "
            "Δ and Δ² (39 values), CSCC = 12 chroma-scale coefficients with Δ and Δ² (36).\n"
            "Writes a float32 .npy of shape (frames, coefficients)."
        ),
    )
    p.add_argument("file", help="audio file (mp3, wav, flac, ogg)")
    p.add_argument("--kind", choices=["mfcc", "cscc"], default="mfcc", help="feature (mfcc)")
    p.add_argument("-o", "--output", required=True, help="output .npy file")
    p.add_argument("--plot", help="also write a spectrogram-style PNG of the features")
    p.add_argument("--sr", type=int, default=22050, help="analysis sample rate in Hz (22050)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run)
    return p


def plot_features(X: np.ndarray, fps: float, kind: str, title: str, path) -> None:
    """Image of the static coefficients over time (the first 13 or 12 columns)."""
    plt = pyplot()
    n_static = X.shape[1] // 3
    fig, ax = plt.subplots(figsize=(10, 3.5), dpi=110)
    extent = (0, len(X) / fps, -0.5, n_static - 0.5)
    S = X[:, :n_static].T
    if kind == "mfcc":
        S = (S - S.mean(axis=1, keepdims=True)) / (S.std(axis=1, keepdims=True) + 1e-9)
    im = ax.imshow(S, aspect="auto", origin="lower", extent=extent, cmap="magma")
    if kind == "cscc":
        ax.set_yticks(range(12), ["C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B"])
        ax.set_ylabel("pitch class")
    else:
        ax.set_yticks(range(13), [f"c{i}" for i in range(1, 13)] + ["logE"])
        ax.set_ylabel("coefficient (z-scored)")
    ax.set_xlabel("time (s)")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, pad=0.01)
    save_figure(fig, path)


def run(args) -> int:
    check_range("--sr", args.sr, 8000, 192000, "Hz")
    try:
        ext = MFCC(args.sr) if args.kind == "mfcc" else CSCC(args.sr)
    except ValueError as exc:
        raise LivedanceError(f"--sr {args.sr}: {exc}") from None
    check_distinct([("-o", args.output), ("--plot", args.plot)], [("FILE", args.file)])
    out = output_path(args.output, args.force)
    plot = output_path(args.plot, args.force) if args.plot else None
    check_readable_file(args.file)
    y, sr = load_audio(args.file, sr=args.sr)
    X = ext.process(y)
    if len(X) == 0:
        raise LivedanceError(f"{display_path(args.file)}: {len(y)} samples "
                             f"({len(y) / sr * 1000:.2f} ms) are shorter than one analysis "
                             f"frame ({ext.win / sr * 1000:.0f} ms): no features")
    buf = io.BytesIO()
    np.save(buf, X)
    atomic_write_bytes(out, buf.getvalue())
    print(f"{out}: {X.shape[0]} frames x {X.shape[1]} {args.kind.upper()} values "
          f"({ext.fps:.0f} frames/s)")
    if plot:
        plot_features(X, ext.fps, args.kind, f"{args.kind.upper()} of {args.file}", plot)
        print(f"{plot}: plot written")
    return 0
