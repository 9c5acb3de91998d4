"""A night in short: the live engine's histories stay bounded and its per-block cost flat.

``bench/soak.py`` plays six hours of corpus music through the engine; this is its short form.
A set of synthetic tunes (four tempi, one in 3/4) with pauses between them, then a 4-min piece
and, after a pause, an 8-min one (a DJ's mix: one section, one dance for minutes) go block by
block through an engine that classifies and re-checks the style.  Every :data:`EVERY` s of
audio the test takes :func:`livedance.history.footprint` of the engine (every history's,
list's and array's size) and the process time of each block.

What it asserts, and why so:

* every history, record or deque with a bound of its own (``keep``, ``maxlen``) is within it;
* every other container is no larger at the end of the 8-min piece than it was at any time
  over the set and the 4-min piece (x 1.25, + 8 values; as the engine stands the largest
  such ratio is 1.18, the tracker's onset blocks, which it bounds itself): a history that
  grows with the stream — per beat, per frame, per piece, or within one long dance — grows
  past that, whatever the machine (kept for every beat: x 1.7; every decision of a dance
  kept: x 2.6); the sizes are the deterministic proxy of a flat cost;
* the median process time per block over the last 2 min is at most 1.5 x the set's: loose,
  because the machine is shared and the median of ~160 blocks still wanders;
* the resident memory grows by at most 30 MB (the night's target is 20 MB over 6 h; the
  allocator's arenas make a few MB of noise).

20 min of audio, as issue 17 asks (the engine, which has to track beats, gate the music and
classify the style, runs at ~25 x real time on one shared core: ~50 s), in 16384-sample
blocks at 10 fps to keep it there (the output is the same for any blocks —
``tests/test_live_engine.py`` — and the per-frame work is the same code at any rate).  Every
history the engine keeps is bounded in beats, frames, seconds or pieces, and 20 min hold ~14
pieces, ~2300 beats, ~50 style windows and an 8-min dance.
"""

from __future__ import annotations

import gc
import resource
import time

import numpy as np

from livedance.audio.synth import make_tune
from livedance.history import footprint
from livedance.live.engine import SR, LiveEngine

SET_MINUTES = 8.0  #: the set with pauses
MID_MINUTES = 4.0  #: then a piece of 4 min
LONG_MINUTES = 8.0  #: and one of 8 min
EVERY = 30.0  #: seconds of audio between two looks at the engine
BLOCK = 16384


def _rss_mb() -> float:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * resource.getpagesize() / 2 ** 20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _night() -> tuple[np.ndarray, float, float]:
    """The audio: tunes with 2.5-s pauses for :data:`SET_MINUTES`, then a piece of
    :data:`MID_MINUTES` and one of :data:`LONG_MINUTES`; and the times (s) the last two end
    and start."""
    tunes = [make_tune(bpm=bpm, meter=m, bars=bars, sr=SR, seed=i).y
             for i, (bpm, m, bars) in enumerate([(120, 4, 20), (100, 4, 16), (128, 4, 22),
                                                  (96, 3, 20), (110, 4, 18)])]
    pause = np.zeros(int(2.5 * SR), np.float32)
    parts, n, k = [], 0, 0
    while n < SET_MINUTES * 60 * SR:
        parts += [pause, tunes[k % len(tunes)]]
        n += len(pause) + len(tunes[k % len(tunes)])
        k += 1
    mid = make_tune(bpm=124, meter=4, bars=int(MID_MINUTES * 124 / 4), sr=SR, seed=8).y
    long = make_tune(bpm=118, meter=4, bars=int(LONG_MINUTES * 118 / 4), sr=SR, seed=9).y
    parts += [pause, mid, pause, long]
    t_mid_end = (n + len(pause) + len(mid)) / SR
    return np.concatenate(parts).astype(np.float32), t_mid_end, t_mid_end + len(pause) / SR


def test_a_night_in_short_keeps_every_history_bounded_and_the_cost_flat(model):
    y, t_mid_end, t_long = _night()
    eng = LiveEngine(model, fps=10.0)  # the style classified and re-checked
    skip = (eng.model, eng.generator)
    looks, cpu = [], []  # (audio s, footprint, rss), (audio s, process s of the block)
    nxt = EVERY
    gc.collect()
    for i in range(0, len(y), BLOCK):
        c = time.process_time()
        eng.process_online(y[i:i + BLOCK])
        cpu.append(((i + BLOCK) / SR, time.process_time() - c))
        if (i + BLOCK) / SR >= nxt:
            nxt += EVERY
            looks.append(((i + BLOCK) / SR, footprint(eng, skip=skip), _rss_mb()))
    eng.finish()
    end = len(y) / SR
    assert len(eng.sections) >= 10 and len(eng.state.figures) > 60  # it danced all along
    assert abs(eng.sections[-1].start - t_long) < 5.0  # the long piece: one section

    # bounded by construction: within the bound
    for t, fp, _ in looks:
        for path, h in fp.items():
            assert h.cap is None or h.size <= h.cap, (t, path, h)

    # every other container: no larger at the end than before
    before = [fp for t, fp, _ in looks if 120.0 <= t <= t_mid_end]
    late = [fp for t, fp, _ in looks if t >= end - 60.0]
    assert before and late
    grown = {}
    for fp in late:
        for path, h in fp.items():
            if h.cap is not None:
                continue
            # the values kept (a history's buffer may be up to four times its rows, by how
            # it grew and shrank, for the same rows)
            was = max((b[path].kept for b in before if path in b), default=None)
            if was is not None and h.kept > 1.25 * was + 8:
                grown[path] = (was, h.kept)
    assert not grown, f"grows with the stream: {grown}"

    # the cost per block: flat, loosely (see the module docstring)
    early = np.median([c for t, c in cpu if 60.0 <= t <= t_mid_end - 120.0])
    final = np.median([c for t, c in cpu if t >= end - 120.0])
    assert final <= 1.5 * early, (early, final)

    # resident memory
    rss0 = next(r for t, _, r in looks if t >= 120.0)
    assert looks[-1][2] - rss0 <= 30.0, (rss0, looks[-1][2])
