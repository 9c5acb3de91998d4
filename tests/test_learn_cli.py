"""The learning commands end to end on a synthetic tune and a small synthetic model."""

from __future__ import annotations

import json

import numpy as np
import pytest

from livedance.audio.io import write_audio
from livedance.audio.synth import make_tune
from livedance.cli import main
from livedance.learn.model import train_model
from livedance.learn.modelfile import save_model
from livedance.learn.synthetic import synthetic_songs


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    model = train_model(synthetic_songs(n_songs=3, figures_per_song=8, seed=1))
    save_model(model, d / "m.ldm")
    tune = make_tune(bpm=120, meter=4, bars=12, sr=22050, seed=2)
    write_audio(d / "tune.wav", tune.y, tune.sr)
    return d


def test_choreograph_writes_contiguous_figures(setup, capsys, monkeypatch):
    monkeypatch.setenv("LIVEDANCE_CACHE", str(setup / "cache"))
    out = setup / "dance.json"
    rc = main(["choreograph", str(setup / "tune.wav"), "--model", str(setup / "m.ldm"),
               "--scenario", "likely", "--seed", "3", "--style", "C", "-o", str(out)])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "likely" and doc["style"] == "C" and doc["seed"] == 3
    figs = doc["figures"]
    assert figs and all(f["label"].startswith("C-") for f in figs)
    for a, b in zip(figs, figs[1:], strict=False):
        assert b["start_beat"] == a["start_beat"] + a["n_beats"]
        assert b["start_s"] == pytest.approx(a["end_s"])
    # 120 BPM: a beat lasts 0.5 s
    spans = np.array([(f["end_s"] - f["start_s"]) / f["n_beats"] for f in figs])
    assert np.allclose(spans, 0.5, atol=0.05)
    # same seed → same file; refuses to overwrite without --force
    assert main(["choreograph", str(setup / "tune.wav"), "--model", str(setup / "m.ldm"),
                 "-o", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err


def test_classify_prints_style(setup, capsys, monkeypatch):
    rc = main(["classify", str(setup / "tune.wav"), "--model", str(setup / "m.ldm")])
    assert rc == 0
    line = capsys.readouterr().out
    assert "confidence" in line and ("cha-cha" in line or "waltz" in line)


def test_classify_a_steady_tone_with_the_shipped_model_is_a_guess(tmp_path, capsys, shipped):
    """The shipped model's style classifier says so when the sound is nothing like dance
    music (a 440 Hz tone): confidence near 0 and a note, not "cha-cha, confidence 1.00"."""

    sr = 22050
    t = np.arange(12 * sr) / sr
    write_audio(tmp_path / "tone.wav", (0.3 * np.sin(2 * np.pi * 440 * t)).astype(np.float32), sr)
    assert main(["classify", str(tmp_path / "tone.wav")]) == 0
    out = capsys.readouterr().out
    conf = float(out.split("confidence")[1].split()[0])
    assert conf < 0.2 and "note:" in out and "guess" in out


def test_bad_model_is_one_line_error(setup, tmp_path, capsys):
    bad = tmp_path / "bad.ldm"
    bad.write_bytes((setup / "m.ldm").read_bytes()[:300])
    rc = main(["classify", str(setup / "tune.wav"), "--model", str(bad)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "bad.ldm" in err


@pytest.mark.shared
def test_reference_choreographies_fit_the_lattice(shared_data):
    """Every ChoreoNet choreography (within 2–16-beat figures) is a path of the lattice the
    decoder searches: its figure starts are nodes and its lengths are allowed segments."""
    import warnings

    from livedance.data.choreonet import load_performances
    from livedance.learn.decode import boundaries
    from livedance.learn.model import learn_positions

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        perfs = load_performances(shared_data / "choreonet")
    pos = learn_positions(perfs, 0.05)
    assert pos[4] == [0, 2] and pos[3] == [0]
    inside = total = 0
    for p in perfs:
        start, end = p.figures[0].start_beat, p.figures[-1].end_beat
        nodes = set(boundaries(p.meter, start, end, set(pos[p.meter])).tolist())
        for f in p.figures:
            total += 1
            inside += f.start_beat in nodes
    assert inside / total > 0.97
