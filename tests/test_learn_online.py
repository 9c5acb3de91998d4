"""The streaming choreographer: figure by figure with bounded lookahead (livedance.learn.online)."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.learn.decode import SCENARIOS
from livedance.learn.online import OnlineChoreographer
from livedance.learn.synthetic import synthetic_songs


def _tuples(segs):
    return [(g.label, g.start_beat, g.n_beats) for g in segs]


def test_unbounded_lookahead_is_the_offline_best_path(trained):
    model, test = trained
    for s in test:
        p = s.perf
        end = p.figures[-1].end_beat
        off = model.choreograph(s.X, p.beats, p.beat_in_bar, p.style, "best", start=0, end=end)
        on = OnlineChoreographer(model, p.style, lookahead=None).process(
            s.X, p.beats, p.beat_in_bar, start=0, end=end)
        assert _tuples(on) == _tuples(off)


@pytest.mark.parametrize("lookahead", [-3, 0, 4, 8])
def test_streamed_equals_whole_song_for_any_feeding(trained, lookahead):
    """Beats and frames arriving in any chunks commit the same figures as the whole-song form
    (exactly: a decision uses only the stream up to its horizon); figures tile the span
    contiguously on lattice nodes."""
    model, test = trained
    s = test[0]
    p = s.perf
    whole = OnlineChoreographer(model, p.style, lookahead=lookahead).process(
        s.X, p.beats, p.beat_in_bar)
    # the stream does not know where the song ends: the last figure may run past it (decided
    # -lookahead beats before its start, it may even start up to that many beats after it)
    assert whole[0].start_beat == 0 and \
        whole[-1].start_beat + min(lookahead, 0) < len(p.beats) <= whole[-1].end_beat
    for a, b in zip(whole[:-1], whole[1:], strict=False):
        assert a.end_beat == b.start_beat
    rng = np.random.default_rng(abs(lookahead))
    for _ in range(2):
        oc = OnlineChoreographer(model, p.style, lookahead=lookahead)
        got, n, k = [], 0, 0
        while n < len(p.beats):
            m = min(len(p.beats), n + int(rng.integers(1, 6)))
            t_end = p.beats[m - 1] + 0.2  # features a little past the last tracked beat
            kk = max(k, int(t_end * s.fps))
            got += oc.process_online(s.X[k:kk], p.beats[n:m], p.beat_in_bar[n:m])
            n, k = m, kk
        got += oc.process_online(s.X[k:], [], []) + oc.finish()
        assert _tuples(got) == _tuples(whole) == _tuples(oc.segments_)
    if lookahead < 0:  # decided before it starts: when its start beat had not been tracked
        oc = OnlineChoreographer(model, p.style, lookahead=lookahead)
        oc.process_online(s.X, [], [])
        for n in range(1, len(p.beats)):
            for g in oc.process_online(s.X[:0], p.beats[n - 1:n], p.beat_in_bar[n - 1:n]):
                assert g.start_beat + lookahead <= max(n - 1, 0) < g.start_beat or n == 1


def test_lookahead_buys_accuracy_on_music_that_tells_the_figures(trained):
    """On synthetic music whose chroma depends on the figure, deciding with 8 beats of
    lookahead recovers the reference figures on most beats; 0 beats (pure prediction from the
    previous figure) recovers fewer."""
    model, test = trained
    rates = {}
    for la in (0, 8):
        hit = tot = 0
        for s in test:
            p = s.perf
            end = p.figures[-1].end_beat
            segs = OnlineChoreographer(model, p.style, lookahead=la).process(
                s.X, p.beats, p.beat_in_bar, start=0, end=end)
            ref = np.concatenate([[f.label] * f.n_beats for f in p.figures])
            got = np.concatenate([[g.label] * g.n_beats for g in segs])[: len(ref)]
            hit += int(np.sum(ref == got))
            tot += len(ref)
        rates[la] = hit / tot
    assert rates[8] > 0.8 and rates[8] > rates[0]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_streams_and_is_seeded(trained, scenario):
    model, test = trained
    s = test[1]
    p = s.perf
    a = OnlineChoreographer(model, p.style, 4, scenario, seed=3).process(s.X, p.beats,
                                                                         p.beat_in_bar)
    b = OnlineChoreographer(model, p.style, 4, scenario, seed=3).process(s.X, p.beats,
                                                                         p.beat_in_bar)
    assert _tuples(a) == _tuples(b) and a[-1].start_beat < len(p.beats) <= a[-1].end_beat
    assert all(g.label in model.style_labels(p.style) for g in a)


def test_bad_arguments(trained):
    model, _ = trained
    with pytest.raises(ValueError, match="scenario"):
        OnlineChoreographer(model, "C", scenario="nope")
    with pytest.raises(ValueError, match="lookahead"):
        OnlineChoreographer(model, "C", lookahead=-65)
    with pytest.raises(ValueError, match="no figures"):
        OnlineChoreographer(model, "Z")


def test_cross_validation_of_the_online_decoder():
    """``cross_validate(lookahead=…)`` scores the streaming decoder like the offline one; with
    unbounded lookahead the best path scores exactly as offline."""
    from livedance.learn.evaluation import cross_validate

    songs = synthetic_songs(n_songs=3, n_figures=3, figures_per_song=8, seed=4)
    off = cross_validate(songs, folds=3, scenarios=("best",))
    on = cross_validate(songs, folds=3, scenarios=("best", "transition"), lookahead=4)
    assert on["lookahead"] == 4 and on["scenarios"]["best"]["measures"] == \
        off["scenarios"]["best"]["measures"]
    assert on["scenarios"]["best"]["penalty"] <= on["scenarios"]["transition"]["penalty"]
    big = cross_validate(songs, folds=3, scenarios=("best",), lookahead=10_000)
    assert big["scenarios"]["best"] == off["scenarios"]["best"]
