"""The live engine's parts on their own, without a model: the level gate, the measure
features' causal standardiser, the beat log and the dance clock driven by beat times alone."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.audio.beats import BeatEvent
from livedance.history import History
from livedance.live.beatlog import BeatLog
from livedance.live.clock import DanceClock, index_lines
from livedance.live.measure import CausalStandardiser
from livedance.live.pose import PoseBlender
from livedance.live.sections import LevelGate
from livedance.motion.skeleton import canonical_skeleton
from livedance.stream import check_streaming

SR = 22050


def _bursts(seconds, on):
    """Noise at -20 dBFS where ``on(t)``, digital silence elsewhere."""
    t = np.arange(int(seconds * SR)) / SR
    y = np.random.default_rng(0).standard_normal(len(t)).astype(np.float32) * 0.1
    return np.where(on(t), y, 0.0).astype(np.float32)


def test_the_level_gate_cuts_sections_at_pauses_whatever_the_blocks():
    y = _bursts(12.5, lambda t: (t < 4.0) | ((t >= 7.0) & (t < 10.0)))
    ev = LevelGate(SR, -50.0, 2.0).process(y)
    assert [(e.data["index"], e.data["state"]) for e in ev] == \
        [(0, "start"), (0, "end"), (1, "start"), (1, "end")]
    g = LevelGate(SR, -50.0, 2.0)
    g.process(y)
    s0, s1 = g.sections[0], g.sections[1]
    assert s0.start == 0.0 and s0.quiet_from == pytest.approx(4.0, abs=0.012)
    assert s0.end == pytest.approx(6.0, abs=0.02) and s1.start == pytest.approx(7.0, abs=0.012)
    assert all(check_streaming(lambda: LevelGate(SR, -50.0, 2.0), y,
                               (1, 255, 256, 1000, 4096)).values())


def test_a_pause_shorter_than_the_gap_does_not_end_the_section():
    y = _bursts(8.0, lambda t: (t < 3.0) | (t >= 4.5))
    g = LevelGate(SR, -50.0, 2.0)
    g.process(y)
    assert len(g.sections) == 1 and g.sections[0].end == np.inf


def test_the_gate_keeps_only_its_last_sections_over_a_long_night():
    g = LevelGate(SR, -50.0, 1.0, keep=4)
    one = _bursts(3.0, lambda t: t < 1.0)
    for _ in range(30):
        g.process_online(one)
    assert len(g.sections) == 30 and g.sections.start > 0 and len(g.sections.kept()) <= 8
    starts, first = g.starts()
    assert first == g._starts.start and np.allclose(np.diff(starts), 3.0, atol=256 / SR)


def test_measure_frames_are_pooled_and_standardised_with_what_was_heard_before():
    X = np.random.default_rng(1).standard_normal((403, 36)) * 3.0 + 5.0
    Z = CausalStandardiser(5).process(X)
    assert Z.shape == (80, 36)
    P = X[:400].reshape(80, 5, 36).mean(axis=1)
    k = 30  # frame k is z-scored with the mean and spread of frames 0..k
    mu, sd = P[: k + 1].mean(axis=0), P[: k + 1].std(axis=0)
    np.testing.assert_allclose(Z[k], (P[k] - mu) / sd, atol=1e-9)
    # pooled frames do not depend on the blocks; the running sums are accumulated per block
    res = check_streaming(lambda: CausalStandardiser(5), X, (1, 5, 7, 403),
                          equal=lambda a, b: np.allclose(a, b, atol=1e-9))
    assert all(res.values()), res


def test_the_beat_log_counts_usable_beats_from_the_stream_start_after_old_ones_go():
    log = BeatLog(keep=8)
    log.add([BeatEvent(0.5 * i, i % 4 + 1, 120.0, 4) for i in range(100)])
    assert len(log) == 100 and log.first > 0 and log.first + len(log.t) == 100
    assert log.usable(49.0, 0.5) == 98  # beats at 0, 0.5, …, 48.0 s: up to 48.5 s
    assert log.usable(1.0, 0.5) == log.first  # nothing kept that early
    assert log.usable(None, 0.5) == 100
    b, b0 = log.upto(98)
    assert b0 == log.first and b0 + len(b) == 98 and b[-1] == 48.5


def _clock(times, fps=100.0, read_ahead=0.0, **kw):
    beats = History()
    beats.extend(times)
    starts = History()
    starts.append(0.0)
    return DanceClock(beats, starts.snapshot, fps=fps, read_ahead=read_ahead, **kw)


def test_the_dance_clock_on_steady_beats_reads_whole_beats_on_them():
    beats = np.arange(40) * 0.5 + 0.25  # 120 BPM
    c = _clock(beats)
    t = np.arange(0, 22.0, 0.01)
    pos, tempo, sec = c.advance(t)
    on = np.isfinite(pos)
    assert on[t > 1.0].all() and (sec[on] == 0).all()
    np.testing.assert_allclose(tempo[t > 2.0], 120.0, rtol=1e-9)
    at = np.interp(beats[4:], t, pos)
    np.testing.assert_allclose(at, np.arange(4, 40), atol=0.03)
    assert np.all(np.diff(pos[on]) >= 0)  # never runs backwards


def test_the_dance_clock_eases_onto_a_beat_that_comes_early_without_jumping():
    beats = np.r_[np.arange(10) * 0.5, 4.9 + np.arange(10) * 0.5]  # one beat 100 ms early
    c = _clock(beats, fps=60.0, read_ahead=0.0)
    t = np.arange(0, 9.0, 1 / 60)
    out = []
    for i in range(0, len(t), 7):  # output frames come a few at a time, as per audio block
        out.append(c.advance(t[i:i + 7])[0])
    pos = np.concatenate(out)
    on = np.isfinite(pos)
    step = np.diff(pos[on])
    assert step.max() < 3 * (2.0 / 60.0)  # at most a few frames' worth of beats per frame
    assert np.all(step >= 0)
    # a second after the early beat the clock is back on the (shifted) beat grid
    k = int(np.searchsorted(t, 4.9 + 2.0))
    assert abs(pos[k] - (10 + (t[k] - 4.9) / 0.5)) < 0.05


def test_the_dance_clocks_loop_steadies_jittery_beats_and_follows_a_ramp_and_a_jump():
    """The engine's phase-locked loop (``LiveEngine``'s ``lock``) against the line through the
    last two beats: on beats put on a 20-ms frame grid (the tracker's) the clock is steadier
    at the true beats (median error 0.012 against 0.022 beat); through a 100 → 130 BPM ramp
    (within 0.05 beat; a tempo gain of 0.1 lagged 0.17 beat behind) and after a 120-ms phase
    jump it is on the beats as the line is."""
    import inspect

    from livedance.live.engine import LiveEngine

    lock = inspect.signature(LiveEngine).parameters["lock"].default
    rng = np.random.default_rng(0)
    true = np.arange(60) * 0.5 + 0.25
    heard = np.round((true + rng.uniform(-0.01, 0.01, len(true))) * 50) / 50  # 20-ms frames
    t = np.arange(0, 30.0, 0.01)

    def errors(beats, at, **kw):
        pos = _clock(beats, **kw).advance(t)[0]
        c = np.interp(at, t, pos)
        return np.abs(c - np.round(c))

    line, loop = errors(heard, true[8:]), errors(heard, true[8:], lock=lock)
    assert np.median(loop) < 0.75 * np.median(line), (loop, line)
    assert np.percentile(loop, 95) <= np.percentile(line, 95)
    bpm = np.concatenate([np.full(16, 100.0), np.linspace(100, 130, 24), np.full(20, 130.0)])
    ramp = np.concatenate([[0.3], 0.3 + np.cumsum(60.0 / bpm)])
    on = errors(ramp, ramp[18:][ramp[18:] < 29.0], lock=lock)
    assert on.max() < 0.05, on
    jump = np.r_[true[:20], true[20:] + 0.12]
    after = errors(jump, jump[23:-3], lock=lock)
    assert after.max() < 0.05, after


def test_least_squares_lines_of_beat_index_against_time():
    times = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    win = np.array([[0, 1], [1, 2], [2, 4]])
    inter, slope, ok = index_lines(times, win, np.ones_like(win, dtype=bool))
    np.testing.assert_allclose(slope, 2.0) and np.testing.assert_allclose(inter, 0.0, atol=1e-12)
    # the same windows on a kept tail of the times, indexed from the stream start
    inter2, slope2, _ = index_lines(times[1:], win[1:], np.ones((2, 2), bool), offset=1)
    np.testing.assert_allclose(slope2, slope[1:]) and np.testing.assert_allclose(inter2, inter[1:])
    assert ok.all()


def test_the_pose_blends_from_rest_into_a_dance_and_anchors_it_where_the_dancer_stood():
    sk = canonical_skeleton()
    pb = PoseBlender(sk, blend_s=0.5)
    n = 60
    t = np.arange(n) / 60.0
    dance = np.tile(sk.zero_pose(1), (n, 1))
    dance[:, 0], dance[:, 2] = 3.0, -2.0  # the dance's own root is elsewhere
    did = np.r_[np.full(10, -1), np.zeros(n - 10, dtype=int)]
    angles, lift = pb.blend(t, did, dance, np.zeros(n))
    assert np.allclose(angles[:10], pb.rest)
    # anchored where the dancer stood (the rest pose at the centre): no slide
    assert np.allclose(angles[-1, [0, 2]], pb.rest[[0, 2]], atol=1e-12)
    w = np.clip((t - t[10]) / 0.5, 0, 1)
    assert np.allclose(angles[10:, 1], pb.rest[1] + w[10:] * (dance[10:, 1] - pb.rest[1]))


def _tracked(times, bib, bpm=140.0, meter=4, strength=None):
    log = BeatLog()
    st = np.full(len(times), np.nan) if strength is None else strength
    log.add([BeatEvent(float(t), int(b), bpm, meter, float(s))
             for t, b, s in zip(times, bib, st, strict=True)])
    return log


def test_danced_beats_pass_on_each_beat_a_margin_after_it_and_halve_on_the_strong_beats():
    from livedance.live.octave import MARGIN, DancedBeats

    t = 1.0 + 60.0 / 140.0 * np.arange(24)
    bib = np.arange(24) % 4 + 1
    tr = _tracked(t, bib)
    d = DancedBeats(tr)
    d.pass_on(t[3] + MARGIN - 1e-6)  # beat 3 is not MARGIN old yet
    assert len(d.log) == 3 and d.stride == 1
    d.set_stride(2, t[7] + MARGIN, 140.0)  # beats 3..7 as they were, halved from 8 on
    assert len(d.log) == 8
    d.pass_on(None)
    kept = d.log.t[8:]
    # every other tracked beat, on the odd places of the tracker's bar (1 and 3)
    assert np.allclose(kept, t[8::2])
    assert np.allclose(d.log.bpm.view()[8:], 70.0)
    assert list(d.log.meters.view()[8:]) == [2] * len(kept)
    assert list(d.log.beat_in_bar.view()[8:]) == [1, 2] * (len(kept) // 2)
    assert d.halved == len(kept)
    # a change decided later never takes back a beat already passed on
    d.set_stride(1, t[-1] + 10.0)
    assert np.allclose(d.log.t, np.append(t[:8], t[8::2]))


def test_halved_beats_follow_the_more_strongly_heard_set_through_missed_beats():
    from livedance.live.octave import DancedBeats

    period = 60.0 / 140.0
    t = period * np.arange(28)
    bib = np.arange(28) % 4 + 1
    real = np.arange(28) % 2 == 1  # the music's beats are the tracker's odd ones here
    strength = np.where(real, 0.6, 0.3)
    keep = np.ones(28, bool)
    keep[[13, 18]] = False  # the tracker misses a real beat and an off-beat
    tr = _tracked(t[keep], bib[keep], strength=strength[keep])
    d = DancedBeats(tr)
    d.set_stride(2, -1.0, 140.0)
    d.pass_on(None)
    # once two beats of each set can be weighed: the real beats, the missed one missed (not
    # replaced by the off-beat after it), never two tracked beats in a row
    want = [i for i in range(28) if real[i] and keep[i] and i >= 5]
    got = d.log.t
    assert np.allclose(got[-len(want):], t[want])
    assert np.all(np.diff(got) > 1.5 * period)
    # without strengths (the hand-made cues) it keeps the grid it started on
    d2 = DancedBeats(_tracked(t, bib))
    d2.set_stride(2, -1.0, 140.0)
    d2.pass_on(None)
    assert np.allclose(d2.log.t, t[0::2])


def _pass_on_in_steps(tr, step, end):
    from livedance.live.octave import DancedBeats

    d = DancedBeats(tr)
    for x in np.arange(0.0, end, step):
        d.pass_on(float(x))
    d.pass_on(None)
    return d


def test_a_beat_the_tracker_missed_is_filled_in_once_it_is_late_and_read_from_then():
    """120 BPM, the tracker misses beat 10: it is danced at its expected time, with the next
    place in the bar, known 0.2 s (0.4 periods) after it; the later beats keep their places;
    the same however the stream is cut."""
    from livedance.live.octave import FILL_LATE, MARGIN

    t = 1.0 + 0.5 * np.arange(20)
    bib = np.arange(20) % 4 + 1
    keep = np.arange(20) != 10
    tr = _tracked(t[keep], bib[keep], bpm=120.0)
    d = _pass_on_in_steps(tr, 0.01, 12.0)
    # (and the beat after the last, at the end of the stream: see the next test)
    assert d.filled == 2 and len(d.log) == 21
    assert np.allclose(d.log.t[:20], t)
    assert list(d.log.beat_in_bar.view()[:20]) == list(bib)
    late = t[10] + FILL_LATE * 0.5
    heard = d.log.heard.view()[:20]
    assert np.isclose(heard[10], late) and np.allclose(np.delete(heard, 10), t[keep])
    # not before it is late: known only then (passed on MARGIN after that)
    from livedance.live.octave import DancedBeats

    e = DancedBeats(tr)
    e.pass_on(late + MARGIN - 1e-6)
    assert len(e.log) == 10
    e.pass_on(late + MARGIN + 1e-6)
    assert len(e.log) == 11 and np.isclose(e.log.t[-1], t[10])
    # any cut of the stream gives the same beats
    for step in (0.023, 0.186, 0.5, 3.0):
        o = _pass_on_in_steps(tr, step, 12.0)
        assert np.array_equal(o.log.t, d.log.t)
        assert np.array_equal(o.log.heard.view(), d.log.heard.view())


def test_a_late_beat_after_a_filled_one_is_not_danced_twice_and_fills_never_come_in_twos():
    from livedance.live.octave import DancedBeats

    t = 1.0 + 0.5 * np.arange(20)
    bib = np.arange(20) % 4 + 1
    # beat 10 comes 0.3 s late (0.6 periods: after the fill's 0.2 s, less than 0.75 P after it)
    late = t.copy()
    late[10] += 0.3
    d = _pass_on_in_steps(_tracked(late, bib), 0.05, 12.0)
    assert d.filled == 2 and np.allclose(d.log.t[:20], t)  # the filled beat stands for it
    # two beats missed in a row: one filled, the gap left after it (the music may have stopped)
    keep = ~np.isin(np.arange(20), [10, 11])
    d = _pass_on_in_steps(_tracked(t[keep], bib[keep]), 0.05, 12.0)
    assert d.filled == 2 and len(d.log) == 20
    assert np.allclose(d.log.t[:19], np.delete(t, 11))
    # not where the beats are unsteady (a swung rubato: intervals 0.42 and 0.58 s), nor while
    # halved
    u = 1.0 + np.cumsum(np.tile([0.42, 0.58], 10))
    keep = np.arange(20) != 10
    assert _pass_on_in_steps(_tracked(u[keep], bib[keep]), 0.05, 14.0).filled == 0
    h = DancedBeats(_tracked(t[keep], bib[keep]))
    h.set_stride(2, -1.0, 120.0)
    h.pass_on(None)
    assert h.filled == 0
    # a passage the tracker briefly doubled (ChoreoNet R/9 at 151 s): at most one beat is
    # filled after it, and none from its own intervals, then the tracked beats again
    v = np.concatenate([1.0 + 0.66 * np.arange(12), 8.26 + 0.33 * np.arange(1, 5),
                        9.58 + 0.66 * np.arange(1, 16)])
    o = _pass_on_in_steps(_tracked(v, np.arange(len(v)) % 4 + 1), 0.05, 21.0)
    assert o.filled <= 2  # (one at the end of the stream)
    got = o.log.t[o.log.t <= v[-1]]
    assert np.allclose(got[got > 10.5], v[v > 10.5])
    # the end of the stream: the beat after the last, as it would have been by any later time
    e = DancedBeats(_tracked(t, bib))
    e.pass_on(None)
    assert e.filled == 1 and np.isclose(e.log.t[-1], t[-1] + 0.5)


def test_the_dance_clock_reads_a_beat_only_once_it_is_heard():
    """A filled beat is known after its time: the clock of a frame uses it once the analysis
    has passed its heard time by the margin, not its own time."""
    times, heard = History(dtype=np.float64), History(dtype=np.float64)
    beats = 1.0 + 0.5 * np.arange(12)
    beats[8] += 0.05  # (off the line, so that whether it is used shows)
    h = beats.copy()
    h[8] += 0.2  # beat 8 filled in, known 0.2 s after it
    times.extend(beats)
    heard.extend(h)
    c = DanceClock(times, lambda: (np.array([0.0]), 0), fps=100.0, heard=heard)
    c0 = DanceClock(times, lambda: (np.array([0.0]), 0), fps=100.0)
    m = DanceClock.BEAT_MARGIN
    x = np.array([beats[8] + m + 0.1])  # past beat 8's time by the margin, not its heard time
    assert c.target(x)[0][0] != c0.target(x)[0][0]
    x = np.array([h[8] + m + 0.01])
    assert np.allclose(c.target(x)[0], c0.target(x)[0])


def test_the_octave_of_a_style_follows_its_tempo_statistics(model):
    st = model.style
    mu = np.exp(st.tempo_[st.styles_.index("R"), 0])  # the corpus' rumba, ~81 BPM
    assert st.octave("R", mu) == 1.0 and st.octave("R", 2 * mu) == 0.5
    assert st.octave("C", 120.0) == 1.0 and st.octave("C", 60.0) == 2.0
    # the tempo term sums over the octave errors: a rumba tracked at double tempo still
    # scores as one, log(octave_error) below its own tempo, far above the unsummed term
    lp = st.tempo_logpdf(2 * mu)
    k = st.styles_.index("R")
    assert lp[k] == pytest.approx(np.log(st.octave_error) + st.tempo_logpdf(mu, 1.0)[k],
                                  abs=0.05)
    assert lp[k] > st.tempo_logpdf(2 * mu, 1.0)[k] + 5.0
    # annotated beats have no octave errors (the evaluation's): the tempo as given
    assert np.allclose(st.tempo_logpdf(2 * mu, octave_error=0.0), st.tempo_logpdf(2 * mu, 1.0))
    e = st.octave_error
    try:
        st.octave_error = 0.0
        assert st.octave("R", 2 * mu) == 1.0
        assert np.allclose(st.tempo_logpdf(2 * mu), st.tempo_logpdf(2 * mu, 1.0))
    finally:
        st.octave_error = e
