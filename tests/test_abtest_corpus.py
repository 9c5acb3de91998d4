"""abtest make on the shared ChoreoNet corpus: the expert's original danced with its capture
takes against a synthesis, on the piece's annotated bar lines (skipped without the data)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from livedance.abtest.conditions import table_from_data
from livedance.abtest.make import make_kit
from livedance.abtest.manifest import read_key, read_manifest
from livedance.cli import main


@pytest.mark.shared
def test_make_on_the_corpus_renders_the_original_and_a_scenario_on_bar_lines(
        shared_data, tmp_path):
    from livedance.corpus import load_corpus
    from livedance.sinks.video import probe_video

    table = table_from_data({"conditions": {"original": {"choreography": "original"},
                                            "best": {"choreography": "best"}},
                             "pairs": [{"a": "original", "b": "best", "segments": 1}]})
    res = make_kit([str(shared_data / "choreonet")], tmp_path / "kit", table, seconds=4.0,
                   seed=2, size=(160, 96), fps=15, jobs=2, progress=False, pieces=["R-3"])
    assert res["segments"] == 1 and res["clips"] == 2
    key = read_key(tmp_path / "kit")
    read_manifest(tmp_path / "kit")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        corpus = load_corpus(shared_data / "choreonet", progress=False)
    perf = next(p for p in corpus.performances if p.id == "R-3")
    down = perf.beats[perf.beat_in_bar == 1]
    for seg in key["segments"]:
        assert seg["song"] == "R-3"
        assert np.min(np.abs(down - seg["start_s"])) < 1e-3  # on the expert's bar lines
        assert np.min(np.abs(down - seg["end_s"])) < 1e-3
        n = {probe_video(tmp_path / "kit" / "clips" / seg[s]["clip"],
                         decode_audio=False).n_frames for s in "ab"}
        assert len(n) == 1 and n.pop() == int(np.floor((seg["end_s"] - seg["start_s"]) * 15
                                                        + 1e-9))


@pytest.mark.shared
def test_make_refuses_a_non_empty_kit_folder_and_an_original_for_songs(shared_data, tmp_path,
                                                                       capsys):
    (tmp_path / "kit").mkdir()
    (tmp_path / "kit" / "x").write_text("mine")
    assert main(["abtest", "make", str(shared_data / "choreonet"), "--out",
                 str(tmp_path / "kit")]) == 2
    assert "not empty (use --force" in capsys.readouterr().err
    assert (tmp_path / "kit" / "x").read_text() == "mine"
    song = next((shared_data / "choreonet" / "music" / "C").glob("*.mp3"))
    t = tmp_path / "t.toml"
    t.write_text('[conditions]\no = { choreography = "original" }\nb = { choreography = '
                 '"best" }\n[[pairs]]\na = "o"\nb = "b"\n')
    assert main(["abtest", "make", str(song), "--out", str(tmp_path / "k2"),
                 "--pairs", str(t)]) == 2
    err = capsys.readouterr().err.strip()
    assert "only corpus pieces have" in err and len(err.splitlines()) == 1
