"""The worker pool (`livedance/pool.py`): results, errors, and stopping at any moment.

The stop tests run in a child Python of their own: they register at-fork hooks (which cannot
be removed) and send signals to the process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from livedance.pool import held_signals, imap

ROOT = Path(__file__).resolve().parents[1]


def _square(x):
    return x * x


def _fail_on_three(x):
    if x == 3:
        raise ValueError("three")
    return x


def test_imap_gives_every_result_in_order_or_as_they_come():
    assert list(imap(_square, range(9), 2)) == [x * x for x in range(9)]
    assert sorted(imap(_square, range(9), 2, ordered=False)) == [x * x for x in range(9)]
    assert list(imap(_square, [], 2)) == []
    assert list(imap(_square, [5], 4)) == [25]


def test_an_error_in_a_worker_is_raised_in_the_parent():
    with pytest.raises(ValueError, match="three"):
        list(imap(_fail_on_three, range(6), 2))


class _Caught(Exception):
    pass


def test_held_signals_defer_a_signal_to_the_end_of_the_block():
    seen = []

    def handler(signum, frame):
        seen.append(signum)
        raise _Caught(signum)

    old = signal.signal(signal.SIGUSR1, handler)
    try:
        with pytest.raises(_Caught):
            with held_signals():
                pass                       # nothing held: nothing happens
            assert seen == []
            # SIGUSR1 is not a held signal: it goes through at once
            with held_signals():
                os.kill(os.getpid(), signal.SIGUSR1)
                for _ in range(1000):
                    pass
        assert seen == [signal.SIGUSR1]
    finally:
        signal.signal(signal.SIGUSR1, old)

    seen.clear()
    old = signal.signal(signal.SIGTERM, handler)
    try:
        reached_end = False
        with pytest.raises(_Caught):
            with held_signals():
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(100000):    # bytecodes: a handler would run here
                    pass
                assert seen == []
                reached_end = True
        assert reached_end and seen == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, old)


def _env() -> dict:
    """The environment of a child Python that imports this checkout's package."""
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _run_child(code: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=timeout, env=_env())


def test_a_stop_signal_that_lands_inside_a_fork_stops_the_pool():
    """The signal arrives inside fork()'s at-fork hooks, as SIGTERM did in `livedance
    evaluate` about one run in twenty: the stop is raised from `imap` (not "ignored" by the
    hook and lost), no job result comes after it, and every started worker is gone."""
    r = _run_child("""
        import logging, os, signal, sys, time
        from livedance.pool import imap

        class Stopped(Exception):
            pass

        def handler(signum, frame):
            raise Stopped(signum)

        signal.signal(signal.SIGTERM, handler)
        logging.getLogger("x")                     # logging's own at-fork hooks are there too
        forks = []
        def after_fork():
            forks.append(1)
            if len(forks) == 2:                    # inside the second worker's fork
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(1000):
                    pass
        os.register_at_fork(after_in_parent=after_fork)

        got = []
        try:
            for v in imap(time.sleep, [0.2] * 6, 3):
                got.append(v)
        except Stopped:
            print("stopped after", len(got), "results")
        else:
            print("not stopped:", len(got), "results")
        import multiprocessing as mp
        print("alive", len(mp.active_children()))
    """)
    assert r.returncode == 0, r.stderr
    assert "Exception ignored" not in r.stderr, r.stderr
    assert r.stdout.splitlines() == ["stopped after 0 results", "alive 0"], (r.stdout, r.stderr)


def test_an_idle_worker_exits_when_its_parent_is_killed(tmp_path):
    """Each worker closes the parent's ends of the earlier workers' pipes it inherited: when
    the parent dies without stopping them (SIGKILL), an idle worker reads end-of-file and
    exits, even while a later worker is still busy."""
    pids = tmp_path / "pids"
    pids.mkdir()
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import os, time
        from livedance.pool import imap

        def job(seconds):
            open(os.path.join({str(pids)!r}, str(os.getpid())), "w").write(str(seconds))
            time.sleep(seconds)
            return seconds

        for v in imap(job, [0.05, 30.0], 2, ordered=False):
            print("done", v, flush=True)
        """)], stdout=subprocess.PIPE, text=True, env=_env())
    try:
        assert parent.stdout.readline().strip() == "done 0.05"
        workers = {int(p.name): float(p.read_text()) for p in pids.iterdir()}
        assert sorted(workers.values()) == [0.05, 30.0]
        idle = next(p for p, s in workers.items() if s < 1)
        busy = next(p for p, s in workers.items() if s > 1)
        parent.kill()
        parent.wait(10)
        deadline = time.time() + 10
        while time.time() < deadline and _alive(idle):
            time.sleep(0.05)
        assert not _alive(idle), "the idle worker outlived its parent"
        assert _alive(busy)
    finally:
        if parent.poll() is None:
            parent.kill()
        for p in pids.iterdir():
            try:
                os.kill(int(p.name), signal.SIGKILL)
            except ProcessLookupError:
                pass


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead and not yet reaped by init, does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"
