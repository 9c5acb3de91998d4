"""The streaming protocol's helpers and the bounded history every live stage keeps."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.history import History
from livedance.stream import Stage, blocks, check_streaming, identical, join, streamed


class RunningMean(Stage):
    """Causal running mean, holding back nothing."""

    def reset(self) -> None:
        self.s, self.n = 0.0, 0

    def process_online(self, x):
        c = self.s + np.cumsum(x)
        n = self.n + np.arange(1, len(x) + 1)
        if len(x):
            self.s, self.n = float(c[-1]), int(n[-1])
        return c / n


class PairSums(Stage):
    """Sums of consecutive pairs: holds an odd sample back until the next block or the end."""

    def reset(self) -> None:
        self.rest = np.zeros(0)

    def process_online(self, x):
        y = np.concatenate([self.rest, x])
        k = len(y) // 2 * 2
        self.rest = y[k:]
        return y[:k].reshape(-1, 2).sum(axis=1)

    def finish(self):
        out, self.rest = self.rest.copy(), np.zeros(0)
        return out


class Leaky(PairSums):
    """A broken stage whose output depends on the block size (a test must catch it)."""

    def process_online(self, x):
        return np.array([len(x)], dtype=float)


def test_a_stage_that_holds_samples_back_streams_like_the_whole_signal():
    x = np.random.default_rng(0).integers(-99, 99, 1001).astype(float)  # exact sums
    assert all(check_streaming(PairSums, x, (1, 2, 3, 64, 5000)).values())
    assert all(check_streaming(RunningMean, x, (1, 9, 1001)).values())


def test_the_parity_check_catches_a_stage_that_depends_on_the_block_size():
    x = np.arange(100.0)
    res = check_streaming(Leaky, x, (1, 100))
    assert res == {1: False, 100: True}


def test_aligned_inputs_are_cut_at_the_same_rows():
    a, b = np.arange(10), np.arange(10) * 10
    pieces = blocks((a, b), 4)
    assert [len(p[0]) for p in pieces] == [4, 4, 2]
    assert all(np.array_equal(p[1], p[0] * 10) for p in pieces)

    class Both(Stage):
        def reset(self):
            pass

        def process_online(self, u, v):
            return u + v

    assert np.array_equal(streamed(Both(), (a, b), 3), a * 11)


def test_join_skips_nothing_and_keeps_lists_and_tuples():
    assert join([None, None]) is None
    assert join([[1], None, [2, 3]]) == [1, 2, 3]
    t = join([(np.ones(2), [1]), (np.zeros(1), [2])])
    assert np.array_equal(t[0], [1, 1, 0]) and t[1] == [1, 2]
    with pytest.raises(TypeError):
        join([{1}, {2}])


def test_identical_means_bit_for_bit():
    assert identical(np.array([np.nan, 1.0]), np.array([np.nan, 1.0]))
    assert not identical(np.array([0.0]), np.array([-0.0]))
    assert not identical(np.zeros(2, np.float32), np.zeros(2))
    assert identical([1.5, "a"], [1.5, "a"]) and not identical([1.5], (1.5,))


def test_history_keeps_absolute_indices_when_old_rows_are_dropped():
    h = History((2,), capacity=4)
    for i in range(10):
        h.append([i, -i])
    assert (h.start, h.end, len(h)) == (0, 10, 10)
    h.drop_before(6)
    assert (h.start, h.end) == (6, 10)
    assert h[7].tolist() == [7, -7]
    assert h.since(8)[:, 0].tolist() == [8, 9]
    with pytest.raises(IndexError):
        h[5]
    h.extend(np.arange(20, dtype=float).reshape(10, 2))
    assert h.end == 20 and h[19].tolist() == [18, 19]
    assert h.view()[:, 0].tolist() == [6, 7, 8, 9] + list(range(0, 20, 2))


def test_a_bounded_history_keeps_memory_flat_over_a_long_stream():
    h = History(keep=100, capacity=8)
    sizes = set()
    for i in range(100_000):
        h.append(float(i))
        if i > 1000:
            sizes.add(len(h._buf))
    assert max(sizes) <= 512
    assert h.end == 100_000 and len(h) >= 100 and h[99_999] == 99_999.0
    assert np.array_equal(h.since(h.end - 100), np.arange(99_900, 100_000, dtype=float))


def test_a_history_that_shrinks_gives_its_buffer_back_and_old_views_stay_valid():
    h = History((3,), capacity=8)
    h.extend(np.arange(30_000, dtype=float).reshape(10_000, 3))
    big = len(h._buf)
    old = h.view()
    h.drop_before(9_990)
    assert len(h._buf) <= max(8, 2 * 10) < big
    assert (h.start, len(h)) == (9_990, 10) and h[9_995].tolist() == [29_985, 29_986, 29_987]
    assert old[-1].tolist() == [29_997, 29_998, 29_999] and len(old) == 10_000
    h.drop_before(h.end)
    assert len(h) == 0 and len(h._buf) == 8 and h.nbytes == 8 * 3 * 8
