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
while it holds its task queue's lock).  A worker closes the parent's ends of the other
workers' pipes it inherited (and of its own), so a worker whose parent is gone reads
end-of-file and exits.

The stop signals are held while a worker is forked (:func:`held_signals`).  A Python signal
handler that runs inside ``fork()`` runs inside its at-fork hooks (logging's, for one), where
CPython reports the exception as "ignored" and drops it: the command then finished its work
and wrote its output after the user had stopped it, and still exited with the signal's code
and a traceback.  Held, the signal is acted on once the worker is started and known, so every
started worker is terminated.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import traceback
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from multiprocessing.connection import wait

from livedance.errors import STOP_SIGNALS


def worker_init() -> None:
    """Signals in a worker: ignore SIGINT/SIGHUP (the parent stops the pool), exit on SIGTERM.

    A worker forked under :func:`held_signals` starts with them blocked; they are unblocked
    here, once its own handlers are in place, so a SIGTERM sent meanwhile ends it now."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_on_term)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


@contextmanager
def held_signals():
    """Hold :data:`STOP_SIGNALS` for the block (a fork): none of their Python handlers runs
    inside it, and one that arrived meanwhile is acted on as the block ends, by the handler
    that was in place before.

    Blocking the signals stops new ones; one whose handler was already due when the block
    began would still run at the next bytecode, so for the block the Python handlers are
    replaced by one that only notes the signal.  A forked child inherits the blocked mask
    (:func:`worker_init` unblocks it).  Outside the main thread, where Python runs no
    handler, it does nothing."""
    if (threading.current_thread() is not threading.main_thread()
            or not hasattr(signal, "pthread_sigmask")):
        yield
        return
    noted: list[int] = []
    before: dict = {}
    try:
        for s in STOP_SIGNALS:
            h = signal.getsignal(s)
            if callable(h):
                before[s] = h
                signal.signal(s, lambda signum, frame: noted.append(signum))
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    finally:
        for s, h in before.items():
            signal.signal(s, h)
    if noted:
        before[noted[0]](noted[0], None)


def _exit_on_term(signum, frame) -> None:
    raise SystemExit(128 + signum)


def _serve(fn: Callable, conn, others: list) -> None:
    worker_init()
    for c in others:  # the parent's ends of this worker's pipe and the earlier ones
        c.close()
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
    workers: list = []
    todo = list(enumerate(jobs))[::-1]
    busy: dict = {}
    done: dict[int, object] = {}
    nxt = 0
    try:
        for _ in range(max(1, min(n_jobs, len(jobs)))):
            with held_signals():
                parent, child = ctx.Pipe()
                inherited = [parent] + [c for _, c in workers]
                p = ctx.Process(target=_serve, args=(fn, child, inherited), daemon=True)
                try:
                    p.start()
                    workers.append((p, parent))
                except BaseException:
                    parent.close()
                    raise
                finally:
                    child.close()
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
