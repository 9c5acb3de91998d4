"""Worker processes that stop cleanly: a small fork pool whose workers leave the stopping to the
parent.

Ctrl-C in a terminal reaches every process of the group.  With a plain process pool each
worker then dies with its own ``KeyboardInterrupt`` traceback while the parent waits for the
others to finish their task, and a SIGTERM to the parent alone (``kill``) left the workers
running for ever.  :func:`imap` runs the jobs in forked workers that ignore SIGINT and SIGHUP:
the parent alone acts on the interrupt (or its SIGTERM, see :mod:`livedance.cli.signals`),
terminates the workers at once and re-raises it.  SIGTERM ends a worker through
``SystemExit``, so its ``finally`` blocks run and an atomic write in progress removes its
temporary file.

Each worker has its own pipe to the parent and no lock is shared (a
:class:`multiprocessing.pool.Pool` can deadlock in ``terminate()`` when a worker is stopped
while it holds its task queue's lock).
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import traceback
from collections.abc import Callable, Iterable, Iterator
from multiprocessing.connection import wait


def worker_init() -> None:
    """Signals in a worker: ignore SIGINT/SIGHUP (the parent stops the pool), exit on SIGTERM."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_on_term)


def _exit_on_term(signum, frame) -> None:
    raise SystemExit(128 + signum)


def _serve(fn: Callable, conn) -> None:
    worker_init()
    while True:
        try:
            item = conn.recv()
        except EOFError:
            return
        if item is None:
            return
        i, job = item
        try:
            conn.send((i, True, fn(job)))
        except Exception as exc:  # noqa: BLE001 - re-raised in the parent
            try:
                conn.send((i, False, exc))
            except Exception:  # noqa: BLE001 - an exception that does not pickle
                conn.send((i, False, RuntimeError(traceback.format_exc(limit=1))))


def _context():
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else None)


def imap(fn: Callable, jobs: Iterable, n_jobs: int, ordered: bool = True) -> Iterator:
    """``fn(job)`` for every job in ``n_jobs`` forked worker processes, yielded as they finish
    (in the order of ``jobs`` with ``ordered``).  An exception in a worker is re-raised here;
    an exception here (Ctrl-C, SIGTERM) or closing the generator terminates the workers."""
    jobs = list(jobs)
    if not jobs:
        return
    ctx = _context()
    workers = []
    for _ in range(max(1, min(n_jobs, len(jobs)))):
        parent, child = ctx.Pipe()
        p = ctx.Process(target=_serve, args=(fn, child), daemon=True)
        p.start()
        child.close()
        workers.append((p, parent))
    todo = list(enumerate(jobs))[::-1]
    busy: dict = {}
    done: dict[int, object] = {}
    nxt = 0
    try:
        for p, conn in workers:
            if todo:
                conn.send(todo.pop())
                busy[conn] = p
        while busy:
            for conn in wait(list(busy)):
                try:
                    i, ok, value = conn.recv()
                except EOFError:
                    raise RuntimeError("a worker process died") from None
                if not ok:
                    raise value
                if todo:
                    conn.send(todo.pop())
                else:
                    del busy[conn]
                if not ordered:
                    yield value
                    continue
                done[i] = value
                while nxt in done:
                    yield done.pop(nxt)
                    nxt += 1
        for _, conn in workers:
            conn.send(None)
        for p, _ in workers:
            p.join()
    finally:
        for p, _ in workers:
            if p.is_alive():
                p.terminate()
        for p, conn in workers:
            p.join(5.0)
            if p.is_alive():  # a worker stuck in C code: it goes anyway
                p.kill()
                p.join()
            conn.close()
