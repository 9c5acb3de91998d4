"""abtest report on planted answers: known means, a sign test computed by hand, bootstrap
intervals, per-participant consistency across the two orders, the CLI, JSON and the PNG."""

from __future__ import annotations

import json

import numpy as np
import pytest

from livedance.abtest.conditions import table_from_data
from livedance.abtest.layout import SongSpan, make_layout
from livedance.abtest.manifest import KEY, clip_names, key_document, write_json
from livedance.abtest.report import analyse, bootstrap_means, sign_test
from livedance.cli import main


@pytest.fixture
def kit(tmp_path):
    """A key for cells (x, y) × 2 segments and (y, y) × 1, and a writer of planted answers
    ``{participant: {(segment, left side): rating}}``."""
    table = table_from_data({"conditions": {"x": {"choreography": "best"},
                                            "y": {"choreography": "likely"}},
                             "pairs": [{"a": "x", "b": "y", "segments": 2},
                                       {"a": "y", "b": "y", "segments": 1}]})
    down = tuple(0.5 + 2.0 * np.arange(100))
    lay = make_layout([SongSpan("s", down, 0.0, 200.0)], [2, 1], 15.0, seed=5)
    write_json(tmp_path / KEY, key_document(lay, table, clip_names(lay), {}))
    tid = {(t.segment, t.left): t.id for t in lay.trials}
    xy = [s.index for s in lay.segments if s.cell == 0]
    yy = [s.index for s in lay.segments if s.cell == 1]

    def plant(answers):
        lines = []
        for k, (p, given) in enumerate(answers.items()):
            lines.append({"type": "start", "participant": p, "index": k, "consent": True})
            for (seg, left), r in given.items():
                lines.append({"type": "answer", "participant": p, "trial": tid[(seg, left)],
                              "rating": r, "plays": 1})
        (tmp_path / "answers.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
        return tmp_path

    return plant, xy, yy


def test_planted_answers_give_the_means_sign_tests_and_consistency_computed_by_hand(kit):
    plant, (s1, s2), (s3,) = kit
    # ratings are for the right clip: left "a" (x) → preference for y = rating, else −rating
    d = plant({
        "P1": {(s1, "a"): 2, (s1, "b"): -2, (s2, "a"): 1, (s2, "b"): -1, (s3, "a"): 0},
        "P2": {(s1, "a"): 1, (s1, "b"): 0, (s2, "a"): -1, (s2, "b"): -1},
        "P3": {(s1, "a"): 1, (s1, "b"): -1, (s2, "a"): 1, (s2, "b"): -1, (s3, "b"): 2},
    })
    rep = analyse(d, n_boot=2000, seed=0)
    xy, yy = rep["cells"]
    # y over x: P1 2,2,1,1  P2 1,0,-1,1  P3 1,1,1,1 → 11/12
    assert xy["answers"] == 12 and xy["mean"] == pytest.approx(11 / 12)
    # per-participant means 1.5, 0.25, 1 → 3 positive, 0 negative: p = 2 · 0.5³
    assert xy["sign_test"] == {"positive": 3, "negative": 0, "ties": 0, "p": pytest.approx(0.25)}
    lo, hi = xy["ci95"]
    assert 0.25 - 1e-9 <= lo < 11 / 12 < hi <= 1.5 + 1e-9
    # the diagonal: P1 0 (left a), P3 −2 (left b: −rating)
    assert yy["answers"] == 2 and yy["mean"] == pytest.approx(-1.0)
    assert yy["sign_test"]["ties"] == 1 and yy["sign_test"]["negative"] == 1
    assert rep["matrix"][0][1] == pytest.approx(11 / 12) and rep["matrix"][1][0] is None
    cons = {c["participant"]: c for c in rep["consistency"]}
    assert (cons["P1"]["agree"], cons["P1"]["both_orders"]) == (2, 2)
    assert (cons["P2"]["agree"], cons["P2"]["both_orders"]) == (0, 2)  # 1 vs 0, −1 vs +1
    assert cons["P2"]["mean_abs_diff"] == pytest.approx(1.5)
    assert cons["P2"]["side_bias"] == pytest.approx(-0.25)
    assert cons["P3"]["agree"] == 2 and cons["P3"]["answers"] == 5
    assert rep["participants"] == 3 and rep["answers"] == 14


def test_the_sign_test_matches_the_binomial_by_hand():
    st = sign_test([1, 2, -1, 0, 3, 1, 1, 1, -2, 1])
    # 7 positive, 2 negative: p = 2 · (C(9,0) + C(9,1) + C(9,2)) / 2⁹ = 92/512
    assert st == {"positive": 7, "negative": 2, "ties": 1, "p": pytest.approx(92 / 512)}
    assert sign_test([0, 0])["p"] == 1.0
    assert sign_test([1] * 10)["p"] == pytest.approx(2 / 1024)


def test_bootstrap_intervals_shrink_to_the_mean_when_participants_agree():
    S = np.array([[3.0, 0.0], [3.0, -2.0], [3.0, 2.0]])
    N = np.array([[3.0, 2.0], [3.0, 2.0], [3.0, 2.0]])
    b = bootstrap_means(S, N, 500, seed=1)
    assert np.allclose(b[:, 0], 1.0)  # everyone's mean is 1
    assert b[:, 1].min() >= -1 - 1e-9 and b[:, 1].max() <= 1 + 1e-9
    assert b[:, 1].std() > 0.1


def test_report_cli_prints_table_6_4_and_writes_json_and_the_matrix_png(kit, tmp_path, capsys):
    plant, (s1, s2), (s3,) = kit
    d = plant({"P1": {(s1, "a"): 2, (s1, "b"): -1, (s3, "a"): 1}})
    out = tmp_path / "plots"
    assert main(["abtest", "report", str(d), "--json", str(tmp_path / "r.json"),
                 "--plots", str(out), "--bootstrap", "200"]) == 0
    text = capsys.readouterr().out
    assert "Table 6.4" in text and "x vs y" in text and "+1.50" in text
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["cells"][0]["mean"] == pytest.approx(1.5)
    assert (out / "matrix.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # no overwrite without --force
    assert main(["abtest", "report", str(d), "--json", str(tmp_path / "r.json")]) == 2
    assert "already exists" in capsys.readouterr().err


def test_a_report_of_a_folder_without_a_key_is_a_one_line_error(tmp_path, capsys):
    assert main(["abtest", "report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "key.json" in err and len(err.splitlines()) == 1
