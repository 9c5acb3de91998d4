"""``livedance beats``: beats and bar lines of an audio file, online (causal) or offline."""

from __future__ import annotations

import sys

import numpy as np

from livedance.audio.beats import OfflineBeatTracker, OnlineBeatTracker
from livedance.audio.io import audio_info, load_audio, stream_audio
from livedance.audio.musicgate import MusicGate, beat_note
from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.common import output_path
from livedance.errors import LivedanceError, atomic_write_bytes, display_path
from livedance.plots import pyplot, save_figure

#: Beat salience (median onset strength at the beats over the median onset strength) below
#: which the beats do not sit on the music's onsets: white and pink noise measure 1.65-1.93,
#: the 30 GTZAN clips of the shared data 2.84-41.5 (classical lowest), a 30 BPM click track 0.
MIN_SALIENCE = 2.3
#: The tracker's fastest beat (BPM, :class:`~livedance.audio.beats.OfflineBeatTracker`).
MAX_BPM = 215.0


def register(sub):
    p = add_command(
        sub,
        "beats",
        example="livedance beats song.mp3 -o song.beats --plot song_beats.png",
        description=(
            "Track beats and bar lines with a bar-pointer model over tempo, meter (3 or 4) and "
            "position in the bar.  Offline (default) decodes the whole file (Viterbi); --online "
            "runs the causal tracker block by block, as livedance does on live input.\n"
            "Writes one line per beat, 'time_s<TAB>beat_in_bar' (1 = downbeat), to stdout or to "
            "-o; a summary (tempo, meter, beats) goes to stderr."
        ),
    )
    p.add_argument("file", help="audio file (mp3, wav, flac, ogg)")
    p.add_argument("--online", action="store_true", help="causal tracker, fed in blocks")
    p.add_argument("--block", type=int, default=512,
                   help="block size in samples for --online (512)")
    p.add_argument("--cues", action="store_true",
                   help="the hand-made onset cues instead of the learned beat activation "
                        "(sometimes better on expressive or non-western music)")
    p.add_argument("-o", "--output", help="output .beats file (default: stdout)")
    p.add_argument("--plot", help="also write a PNG: waveform, onset strength, beats, bars")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run)
    return p


def format_beats(beats: np.ndarray, beat_in_bar: np.ndarray) -> str:
    """The ``.beats`` text: ``time_s<TAB>beat_in_bar`` per line (3 decimals)."""
    return "".join(f"{t:.3f}\t{int(b)}\n" for t, b in zip(beats, beat_in_bar, strict=True))


def plot_beats(y: np.ndarray, sr: int, result, title: str, path) -> None:
    """Waveform, onset strength, beats and bar lines (cf. thesis Fig. 3.6)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(11, 5), dpi=110, sharex=True)
    step = max(1, len(y) // 20000)
    t = np.arange(0, len(y), step) / sr
    axes[0].plot(t, y[::step], lw=0.4, color="0.3")
    axes[0].set_ylabel("waveform")
    on = result.onset
    ft = np.arange(len(on)) / result.fps
    if len(on):
        axes[1].plot(ft, on[:, 0] / (on[:, 0].max() + 1e-9), lw=0.7, label="onset strength")
        axes[1].plot(ft, on[:, 1] / (on[:, 1].max() + 1e-9) - 1.1, lw=0.7, label="low band")
    for ax in axes:
        for b, k in zip(result.beats, result.beat_in_bar, strict=True):
            ax.axvline(b, color="C3" if k == 1 else "C2", lw=1.6 if k == 1 else 0.6,
                       alpha=0.9 if k == 1 else 0.6)
    axes[1].set_yticks([])
    axes[1].set_xlabel("time (s)")
    if len(on):
        axes[1].legend(loc="upper right", fontsize=8)
    axes[0].set_title(title)
    save_figure(fig, path)


def pulse_notes(result) -> tuple[str | None, str | None]:
    """One-line notes when the tempo found is not a steady pulse of the music.

    Two checks on the tracker's onset strength ``result.onset[:, 0]`` (at ``result.fps``):

    * beat salience — the median over beats of the strongest onset within ±2 frames of the
      beat, over the median onset strength — below :data:`MIN_SALIENCE`: the beats do not sit
      on onsets (noise; clicks slower than the tracker's slowest beat);
    * the onset autocorrelation at a lag shorter than the fastest beat period (60/215 s)
      reaching 90 % of its value at the beat period, where that is strong (>= 0.5): an even
      pulse faster than the tracker's range, of which the tempo counts every 2nd or 3rd.

    Returns
    -------
    salience, fast : str or None
        The note of each check, ``None`` where it passed (or the result is too short).
    """
    on = np.asarray(result.onset[:, 0], dtype=float) if len(result.onset) else np.zeros(0)
    fps = float(result.fps)
    if len(result.beats) < 4 or len(on) < 8:
        return None, None
    fr = np.clip(np.round(result.beats * fps).astype(int), 0, len(on) - 1)
    peak = np.array([on[max(0, f - 2):f + 3].max() for f in fr])
    salience = float(np.median(peak) / (np.median(on) + 1e-9))
    if salience < MIN_SALIENCE:
        return (f"no clear pulse (the beats found do not fall on the music's onsets: salience "
                f"{salience:.1f} < {MIN_SALIENCE:g}): the tempo is a guess"), None
    x = on - on.mean()
    n = len(x)
    spec = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(spec * np.conj(spec), 2 * n)[:n] / np.arange(n, 0, -1)
    ac = ac / (ac[0] + 1e-12)
    lag_t = int(round(np.median(np.diff(result.beats)) * fps))
    a_beat = float(ac[max(1, lag_t - 1):lag_t + 2].max()) if lag_t + 2 <= n else 0.0
    lo, hi = max(1, int(np.ceil(fps * 60 / 600))), int(np.floor(fps * 60 / MAX_BPM))
    if hi > lo and a_beat >= 0.5:
        k = lo + int(np.argmax(ac[lo:hi]))
        if ac[k] >= 0.9 * a_beat:
            return None, (f"an even pulse at about {60 * fps / k:.0f} BPM, faster than the "
                          f"tracker's range (up to {MAX_BPM:g} BPM): the tempo counts one pulse "
                          f"in {max(2, round(lag_t / k))}")
    return None, None


def run(args) -> int:
    if args.block <= 0:
        raise LivedanceError(f"--block must be a positive number of samples, got {args.block}")
    check_distinct([("-o", args.output), ("--plot", args.plot)], [("FILE", args.file)])
    out = output_path(args.output, args.force) if args.output else None
    plot = output_path(args.plot, args.force) if args.plot else None
    info = audio_info(args.file)
    sr = info.samplerate
    y = None
    if args.online:
        tracker = OnlineBeatTracker(sr, activation=None if args.cues else "default")
        gate, heard = MusicGate(sr), []
        blocks = []
        for block in stream_audio(args.file, block_size=args.block):
            tracker.process_online(block)
            heard.append(gate.process_online(block))
            if plot:
                blocks.append(block)
        tracker.finish()
        result = tracker.result()
        note = beat_note(np.concatenate(heard + [gate.finish()]))
        if plot:
            y = np.concatenate(blocks) if blocks else np.zeros(0, np.float32)
    else:
        y, sr = load_audio(args.file)
        result = OfflineBeatTracker(sr, activation=None if args.cues else "default").process(y)
        note = beat_note(MusicGate(sr).process(y))
    text = format_beats(result.beats, result.beat_in_bar)
    if out:
        atomic_write_bytes(out, text.encode())
    else:
        sys.stdout.write(text)
    tempo = f"{result.tempo:.1f} BPM" if np.isfinite(result.tempo) else "no tempo"
    where = f"{out}: " if out else ""
    print(f"{where}{len(result.beats)} beats, {len(result.downbeats)} bars, {tempo}, "
          f"meter {result.meter} ({'online' if args.online else 'offline'})", file=sys.stderr)
    salience, fast = pulse_notes(result)
    note = fast or note or salience  # the most specific reason first: a pulse out of range
    if note:
        print(f"{display_path(args.file)}: note: {note}", file=sys.stderr)
    if plot:
        plot_beats(y, sr, result, f"beats of {args.file}", plot)
        print(f"{plot}: plot written", file=sys.stderr)
    return 0
