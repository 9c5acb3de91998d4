"""ChoreoNet performance reader: alignment of beat-counted figures onto machine beats."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from livedance.data.beatfile import read_beats
from livedance.data.choreonet import (
    ChoreoNetWarning,
    load_performances,
    parse_movement,
    read_choreography,
)
from livedance.data.corpus import HOLD
from livedance.errors import LivedanceError


def _write_beats(path: Path, times: np.ndarray, meter: int, first: int = 1) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"{t:.3f}\t{(first - 1 + i) % meter + 1}" for i, t in enumerate(times)]
    path.write_text("\n".join(lines) + "\n")


def _write_audio(path: Path, seconds: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    sf.write(str(path), np.zeros(int(seconds * 8000), np.float32), 8000, format="WAV")


def _make_corpus(tmp: Path) -> Path:
    root = tmp / "choreonet"
    (root / "choreography").mkdir(parents=True)
    period = 0.5
    # dance 1: starts at 2.2 s (frame 55), 1 + 4 + 2(HOLD) + 4 beats ... end_pos at the dance end
    d1 = {"dance_id": 1, "dance_type": "C", "start_pos": 55, "movements":
          ["C-0-1", "C-3-2", "HOLD", "C-4-1", "C-0-6"], "durations": [8, 4, 2, 4, 8]}
    d1["end_pos"] = int(round((2.2 + 26 * period) * 25))
    # dance 2: counts far longer than the music -> skipped
    d2 = {"dance_id": 2, "dance_type": "C", "start_pos": 0, "end_pos": 100,
          "movements": ["C-1-1"] * 10, "durations": [40] * 10}
    # dance 3: no music at all -> skipped
    d3 = {"dance_id": 3, "dance_type": "C", "start_pos": 0, "end_pos": 100,
          "movements": ["C-1-1"], "durations": [4]}
    # dance 4: end_pos says 20 beats later than the counts -> kept but flagged
    d4 = {"dance_id": 4, "dance_type": "C", "start_pos": 0, "end_pos": int((8 + 20) * period * 25),
          "movements": ["C-1-1", "C-2-1"], "durations": [4, 4]}
    (root / "choreography" / "C.json").write_text(json.dumps([d1, d2, d3, d4]))
    # beats: tracked up to 12 s only, audio lasts 20 s -> dance 1 needs extrapolation
    t = 0.25 + period * np.arange(24)       # last tracked beat 11.75 s
    _write_beats(root / "beats" / "C" / "1.beats", t, 4)
    _write_audio(root / "music" / "C" / "1.wav", 20.0)
    _write_beats(root / "beats" / "C" / "2.beats", t, 4)
    _write_audio(root / "music" / "C" / "2.wav", 12.5)
    _write_beats(root / "beats" / "C" / "4.beats", 0.25 + period * np.arange(80), 4)
    _write_audio(root / "music" / "C" / "4.wav", 41.0)
    return root


def test_parse_movement():
    assert parse_movement("C", "C-12-3") == ("C-12", "C-12-3")
    assert parse_movement("R", "HOLD") == (HOLD, None)
    assert parse_movement("T", "START") == ("T-0", None)
    with pytest.raises(ValueError):
        parse_movement("C", "R-1-1")


def test_alignment_on_synthetic_corpus(tmp_path):
    root = _make_corpus(tmp_path)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        perfs = load_performances(root)
    msgs = " ".join(str(x.message) for x in w if issubclass(x.category, ChoreoNetWarning))
    assert "C-3" in msgs and "without music" in msgs
    assert "C-2: skipped" in msgs
    assert "C-4: kept, poor fit" in msgs
    assert [p.id for p in perfs] == ["C-1", "C-4"]
    p = perfs[0]
    # start_pos 2.2 s -> nearest tracked beat is 2.25 s (index 4)
    assert p.fit["start_beat"] == 4
    assert p.fit["start_offset_s"] == pytest.approx(0.05)
    assert [f.label for f in p.figures] == ["C-0", "C-3", HOLD, "C-4", "C-0"]
    assert [f.take for f in p.figures] == ["C-0-1", "C-3-2", None, "C-4-1", "C-0-6"]
    assert [f.start_beat for f in p.figures] == [4, 12, 16, 18, 22]
    assert p.figures[0].is_pose and p.figures[2].is_hold and not p.figures[1].is_pose
    # contiguous
    for a, b in zip(p.figures[:-1], p.figures[1:], strict=True):
        assert a.end_beat == b.start_beat
    # 4 + 26 + 1 = 31 beats needed, 24 tracked -> 7 extrapolated at the 0.5 s period
    assert p.fit["extrapolated_beats"] == 7 and p.fit["tracked_beats"] == 24
    assert np.allclose(np.diff(p.beats), 0.5)
    assert list(p.beat_in_bar[-3:]) == [(28 % 4) + 1, (29 % 4) + 1, (30 % 4) + 1]
    assert p.fit["end_pos_reading"] == "dance_end"
    assert abs(p.fit["end_pos_error_beats"]) < 0.6
    assert p.fit["ok"] is True
    assert p.figure_times(1) == pytest.approx((6.25, 8.25))
    bad = perfs[1]
    assert bad.fit["ok"] is False and bad.fit["problems"]
    assert load_performances(root, include_flagged=False, warn=False)[0].id == "C-1"


def test_malformed_inputs(tmp_path):
    f = tmp_path / "C.json"
    f.write_text("{not json")
    with pytest.raises(LivedanceError, match="not valid JSON"):
        read_choreography(f)
    f.write_text(json.dumps([{"dance_id": 1, "start_pos": 0, "end_pos": 1,
                              "movements": ["C-1-1"], "durations": [4, 4]}]))
    with pytest.raises(LivedanceError, match="equal length"):
        read_choreography(f)
    f.write_text(json.dumps([{"dance_id": 1, "start_pos": 0, "end_pos": 1,
                              "movements": ["X"], "durations": [4]}]))
    with pytest.raises(LivedanceError, match="unexpected movement"):
        read_choreography(f)
    b = tmp_path / "x.beats"
    b.write_text("0.5\t1\n0.4\t2\n")
    with pytest.raises(LivedanceError, match="not increasing"):
        read_beats(b)
    b.write_text("abc\n")
    with pytest.raises(LivedanceError, match="line 1"):
        read_beats(b)
    with pytest.raises(LivedanceError, match="not a ChoreoNet"):
        load_performances(tmp_path)


@pytest.mark.shared
def test_real_choreonet(shared_data):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        perfs = load_performances(shared_data / "choreonet")
    by_style = {}
    for p in perfs:
        by_style.setdefault(p.style, []).append(p)
        assert p.audio is not None and p.audio.exists()
        assert p.figures[0].start_beat == p.fit["start_beat"]
        assert p.figures[-1].end_beat < len(p.beats)
        for a, b in zip(p.figures[:-1], p.figures[1:], strict=True):
            assert a.end_beat == b.start_beat
        assert p.meter == (3 if p.style == "W" else 4)
        assert all(f.label == HOLD or f.label.startswith(p.style + "-") for f in p.figures)
    # 6 C, 8 R, 3 T, 12 W pieces have music; tango 5's counts cannot fit its 109 s of music
    assert {s: len(v) for s, v in by_style.items()} == {"C": 6, "R": 8, "T": 2, "W": 12}
    good = [p for p in perfs if p.fit["ok"]]
    assert len(good) >= 20
    # where the fit is good, end_pos agrees with the counted beats within a bar
    assert all(abs(p.fit["end_pos_error_beats"]) <= 4 for p in good)
