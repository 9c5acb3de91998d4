"""Worker processes that stop cleanly: a fork pool whose workers leave the stopping to the
parent.

Ctrl-C in a terminal reaches every process of the group.  With a plain process pool each
worker then dies with its own ``KeyboardInterrupt`` traceback (22 lines from ``livedance
train``) while the parent waits for the others to finish their task.  :func:`imap` runs the
jobs in a ``fork`` pool whose workers ignore SIGINT and SIGHUP: the parent alone gets the
interrupt (or its SIGTERM, see :mod:`livedance.cli.signals`), terminates the pool at once and
re-raises it.  SIGTERM — what :meth:`multiprocessing.pool.Pool.terminate` sends — ends a worker
through ``SystemExit``, so its ``finally`` blocks run and an atomic write in progress removes
its temporary file.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from collections.abc import Callable, Iterable, Iterator


def worker_init() -> None:
    """Initializer of the pool's workers: ignore SIGINT/SIGHUP, exit on SIGTERM."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_on_term)


def _exit_on_term(signum, frame) -> None:
    raise SystemExit(128 + signum)


def _context():
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else None)


def imap(fn: Callable, jobs: Iterable, n_jobs: int, ordered: bool = True) -> Iterator:
    """``fn(job)`` for every job in ``n_jobs`` worker processes, yielded as they finish
    (in order with ``ordered``).  An exception in a worker is re-raised here; an exception
    here (Ctrl-C, SIGTERM) or closing the generator terminates the workers at once."""
    jobs = list(jobs)
    pool = _context().Pool(max(1, min(n_jobs, len(jobs))), initializer=worker_init)
    try:
        it = pool.imap(fn, jobs) if ordered else pool.imap_unordered(fn, jobs)
        yield from it
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
