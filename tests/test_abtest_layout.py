"""abtest layout and tables: segments on bar lines, Table 6.3's cells in both orders, balance,
seeded reproducibility, and one-line errors for bad tables."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from livedance.abtest.conditions import load_table, table_6_3, table_from_data
from livedance.abtest.layout import (
    SongSpan,
    bar_windows,
    make_layout,
    participant_sequence,
)
from livedance.abtest.manifest import clip_names, key_document, manifest_document
from livedance.errors import LivedanceError


def songs(n=6, seconds=200.0, seed=0):
    """Songs with steady bars of slightly different tempi (downbeats every 4 beats)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        bar = 4 * 60.0 / rng.uniform(90, 130)
        down = tuple(0.4 + bar * np.arange(int(seconds / bar)))
        out.append(SongSpan(f"s{i}", down, lo=5.0, hi=seconds - 5.0))
    return out


def test_the_scenarios_are_the_decoders():
    from livedance.abtest.conditions import SCENARIOS
    from livedance.learn.decode import SCENARIOS as DECODER

    assert SCENARIOS == tuple(DECODER)


def test_table_6_3_has_35_segments_with_one_per_diagonal_and_three_per_other_cell():
    t = table_6_3()
    assert list(t.conditions) == ["original", "best", "likely", "exchangeable", "transition"]
    assert t.n_segments == 35 and len(t.cells) == 15
    assert all(c.segments == (1 if c.diagonal else 3) for c in t.cells)
    assert table_6_3(with_original=False).n_segments == 4 * 1 + 6 * 3


def test_segments_start_and_end_on_downbeats_inside_the_span_and_never_overlap():
    ss = songs()
    lay = make_layout(ss, [c.segments for c in table_6_3().cells], 15.0, seed=4)
    assert len(lay.segments) == 35
    by = {s.song: s for s in ss}
    for seg in lay.segments:
        d = np.array(by[seg.song].downbeats)
        assert np.min(np.abs(d - seg.start)) < 1e-9 and np.min(np.abs(d - seg.end)) < 1e-9
        assert by[seg.song].lo <= seg.start and seg.end <= by[seg.song].hi
        assert 12.0 < seg.duration < 18.0  # whole bars nearest 15 s
    for song in by:
        mine = sorted((s.start, s.end) for s in lay.segments if s.song == song)
        assert all(a[1] <= b[0] for a, b in zip(mine, mine[1:]))
    counts = Counter(s.song for s in lay.segments)
    assert max(counts.values()) - min(counts.values()) <= 1  # spread over the songs


def test_every_cell_gets_its_segments_and_every_segment_is_shown_in_both_orders():
    cells = table_6_3().cells
    lay = make_layout(songs(), [c.segments for c in cells], 15.0, seed=1)
    assert Counter(s.cell for s in lay.segments) == {i: c.segments for i, c in enumerate(cells)}
    per_seg = Counter((t.segment, t.left) for t in lay.trials)
    assert len(lay.trials) == 70 and set(per_seg.values()) == {1}
    assert {k[1] for k in per_seg} == {"a", "b"}
    # sibling pairs: the same segment, opposite sides, every trial once
    tr = {t.id: t for t in lay.trials}
    assert sorted(x for p in lay.pairs for x in p) == sorted(tr)
    assert all(tr[a].segment == tr[b].segment and tr[a].left != tr[b].left for a, b in lay.pairs)


def test_first_orders_are_balanced_within_each_cell():
    cells = table_6_3().cells
    lay = make_layout(songs(), [c.segments for c in cells], 15.0, seed=9)
    tr = {t.id: t for t in lay.trials}
    seg_cell = {s.index: s.cell for s in lay.segments}
    for c, cell in enumerate(cells):
        firsts = [tr[a].left for a, _ in lay.pairs if seg_cell[tr[a].segment] == c]
        n_ab = firsts.count("a")
        assert abs(n_ab - (len(firsts) - n_ab)) <= 1, (cell, firsts)


def test_the_same_seed_gives_the_same_layout_and_another_seed_another():
    sizes = [c.segments for c in table_6_3().cells]
    a = make_layout(songs(), sizes, 15.0, seed=3).to_dict()
    b = make_layout(songs(), sizes, 15.0, seed=3).to_dict()
    c = make_layout(songs(), sizes, 15.0, seed=4).to_dict()
    assert a == b and a != c


def test_participant_orders_show_each_trial_once_and_mirror_between_pairs_of_participants():
    lay = make_layout(songs(), [c.segments for c in table_6_3().cells], 15.0, seed=2)
    n = len(lay.pairs)
    sib = {a: b for a, b in lay.pairs} | {b: a for a, b in lay.pairs}
    seqs = [participant_sequence(lay.pairs, lay.seed, i) for i in range(4)]
    for s in seqs:
        assert sorted(s) == sorted(sib) and len(s) == 2 * n
        first_block = set(s[:n])
        assert all(sib[t] not in first_block for t in first_block)  # one order per segment
        assert sib[s[n - 1]] != s[n]  # never the same segment twice in a row at the seam
    assert set(seqs[0][:n]) == {a for a, _ in lay.pairs}
    assert set(seqs[1][:n]) == {b for _, b in lay.pairs}  # participant 1 mirrors 0
    assert seqs[0] != seqs[2]  # shuffled anew for the next pair of participants
    assert participant_sequence(lay.pairs, lay.seed, 2) == seqs[2]  # resumable: deterministic


def test_the_manifest_names_no_condition_and_its_clip_names_are_random():
    t = table_6_3()
    lay = make_layout(songs(), [c.segments for c in t.cells], 15.0, seed=0)
    clips = clip_names(lay)
    doc = manifest_document(lay, clips, "test")
    text = str(doc).lower()
    for word in ["original", "best", "likely", "exchangeable", "transition", "'a'", "'b'",
                 "condition", "cell", "segment"]:
        assert word not in text
    assert len(set(clips.values())) == 70
    assert set(doc["trials"]) == {t.id for t in lay.trials}
    # the key knows: a diagonal cell shows variant 0 against variant 1 of its condition
    key = key_document(lay, t, clips, {})
    for seg in key["segments"]:
        cell = t.cells[seg["cell"]]
        assert (seg["a"]["condition"], seg["b"]["condition"]) == (cell.a, cell.b)
        assert (seg["a"]["variant"], seg["b"]["variant"]) == ((0, 1) if cell.diagonal else (0, 0))


def test_bar_windows_end_on_the_downbeat_nearest_the_length():
    w = bar_windows([0, 2, 4, 6, 8, 10, 12], lo=0, hi=12, seconds=5.0)
    assert w[0] == (0.0, 4.0) or w[0] == (0.0, 6.0)
    assert all(e <= 12 and e - s >= 2.5 for s, e in w)
    assert bar_windows([0, 2, 4], 0, 4, seconds=15.0) == []


def test_too_few_bars_for_the_table_is_a_one_line_error():
    with pytest.raises(LivedanceError, match="only .* segments .* needs 35"):
        make_layout(songs(n=1, seconds=100.0), [c.segments for c in table_6_3().cells], 15.0, 0)


def test_a_table_file_defines_conditions_and_cells(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text('[conditions]\nmlpg = { choreography = "best" }\n'
                 'thesis = { choreography = "best", method = "thesis", variation = 1.0 }\n'
                 '[[pairs]]\na = "mlpg"\nb = "thesis"\nsegments = 6\n'
                 '[[pairs]]\na = "thesis"\nb = "thesis"\n')
    t = load_table(p)
    assert [(c.a, c.b, c.segments) for c in t.cells] == [("mlpg", "thesis", 6),
                                                         ("thesis", "thesis", 1)]
    assert t.conditions["thesis"].method == "thesis" and t.conditions["thesis"].variation == 1.0
    assert not t.needs_original


@pytest.mark.parametrize("text, match", [
    ('[conditions]\nx = { choreography = "best" }\n', "pairs"),
    ('[conditions]\nx = { choreography = "nope" }\n[[pairs]]\na="x"\nb="x"\n', "choreography"),
    ('[conditions]\nx = { choreography = "best", method = "gan" }\n[[pairs]]\na="x"\nb="x"\n',
     "method"),
    ('[conditions]\nx = { choreography = "best" }\n[[pairs]]\na="x"\nb="y"\n', "'y'"),
    ('[conditions]\nx = { choreography = "best", model = "no.ldm" }\n[[pairs]]\na="x"\nb="x"\n',
     "does not exist"),
    ('[conditions]\nx = { choreography = "best" }\n[[pairs]]\na="x"\nb="x"\nsegments=0\n',
     "segments"),
    ('[conditions]\nx = { choreography = "original", method = "thesis" }\n'
     '[[pairs]]\na="x"\nb="x"\n', "capture itself"),
    ("[conditions\n", "not valid TOML"),
])
def test_a_bad_table_file_is_a_one_line_error_naming_it(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(LivedanceError, match=match) as e:
        load_table(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_two_model_files_make_two_conditions(tmp_path):
    (tmp_path / "a.ldm").write_bytes(b"x")
    (tmp_path / "b.ldm").write_bytes(b"y")
    t = table_from_data({"conditions": {"m1": {"choreography": "best", "model": "a.ldm"},
                                        "m2": {"choreography": "best", "model": "b.ldm"}},
                         "pairs": [{"a": "m1", "b": "m2", "segments": 2}]}, base=tmp_path)
    assert t.conditions["m1"].model == str((tmp_path / "a.ldm").resolve())
    assert t.conditions["m1"].model != t.conditions["m2"].model
