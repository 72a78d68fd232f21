"""One sequence produced by several processes in turn: process ``w`` of ``n`` produces items ``w``, ``w + n``, ...
and they come back merged in order, as one process producing all of them would give them.

Threads would not do: segmenting a frame is mostly short numpy calls that hold Python's lock. Each process keeps to
one BLAS thread, because with one process per core OpenBLAS's idle threads spin on the cores the others need
(measured: two processes perceiving every other frame of a replay gave 15 frames/s with OpenBLAS's two threads
each, 28 with one). The processes are forked from a server process that has imported the producer's module once
(``forkserver``: a fork of a process without threads is safe, and a process of its own need not import numpy,
scipy and open3d again, about 3 s); where there is no forkserver they are spawned.
"""

from __future__ import annotations

import multiprocessing
import pickle
import queue
import traceback
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

__all__ = ["InTurn", "ProducerDied", "start_server"]

T = TypeVar("T")

_DEPTH = 2  # items a process may produce ahead of the consumer
_POLL_S = 0.5  # how often a waiting consumer checks that the producer is still alive
_DONE = b"done"


class ProducerDied(RuntimeError):
    """A producing process ended without finishing its items or saying why (killed, or out of memory)."""


def _context(module: str) -> Any:
    """The processes' start method: forkserver, with ``module`` imported once in the server."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([module])  # takes effect when the server starts (once per Python process)
    return ctx


def start_server(module: str) -> None:
    """Start the server that :class:`InTurn`'s processes are forked from, with ``module`` (the producers') imported
    in it, without waiting for it.

    Its imports take seconds (kbrec's perception: about 3 s), and the first processes forked wait for them:
    started early, while the caller loads its models, they cost nothing. Only the first call in a Python process
    starts a server (later ones, and ``InTurn``, keep its imports); where processes are spawned it does nothing.
    """
    if _context(module).get_start_method() == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()


def _produce(produce: Callable[[Any, int, int], Iterable[Any]], job: Any, share: int, shares: int,
             out: Any) -> None:
    """A producing process: every item pickled here (so that an item that does not pickle is an error the
    consumer sees), then ``_DONE``; an exception is sent in place of the item it prevented."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    try:
        for item in produce(job, share, shares):
            out.put(pickle.dumps(("item", item), protocol=pickle.HIGHEST_PROTOCOL))
    except BaseException as exc:  # everything reaches the consumer, which raises it at its place
        try:
            message = pickle.dumps(("raised", exc), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # an exception that does not pickle: its text and traceback
            text = "".join(traceback.format_exception(exc))
            message = pickle.dumps(("raised", RuntimeError(f"in a producing process: {text}")))
        out.put(message)
        return
    out.put(_DONE)


class InTurn(Iterator[T]):
    """The items of ``produce(job, share, processes)`` for share 0 ... processes - 1, each in its own process,
    taken in turn: the first item of share 0, the first of share 1, ..., the second of share 0, ...

    The processes start at once (they work while the caller prepares) and are ended by :meth:`close` (or leaving a
    ``with`` block), which the caller must call, having read all items or not. ``produce`` is a module-level
    function and ``job`` pickles (both are sent to the processes). The sequence ends at the first share that has no
    item at its turn. An exception a share raises is raised here at its place.

    Raises
    ------
    ProducerDied
        (From iterating.) A process ended without its items or an exception: killed, or out of memory.
    """

    def __init__(self, produce: Callable[[Any, int, int], Iterable[T]], job: Any, processes: int) -> None:
        if processes < 1:
            raise ValueError(f"processes must be at least 1; got {processes}")
        ctx = _context(produce.__module__)
        self._outs = [ctx.Queue(maxsize=_DEPTH) for _ in range(processes)]
        self._workers = [ctx.Process(target=_produce, args=(produce, job, w, processes, self._outs[w]), daemon=True,
                                     name=f"kbrec-{produce.__name__}-{w}") for w in range(processes)]
        self._turn, self._ended = 0, False
        try:
            for w in self._workers:
                w.start()
        except BaseException:
            self.close()
            raise

    def __next__(self) -> T:
        if self._ended:
            raise StopIteration
        w = self._turn % len(self._workers)
        message = _next(self._outs[w], self._workers[w])
        if message == _DONE:
            self._ended = True
            raise StopIteration
        kind, value = pickle.loads(message)
        if kind == "raised":
            self._ended = True
            raise value
        self._turn += 1
        return value

    def close(self) -> None:
        """End the processes (those still working are terminated: they only read)."""
        self._ended = True
        for w in self._workers:
            if w.is_alive():
                w.terminate()
        for w in self._workers:
            if w.pid is not None:
                w.join()
        for out in self._outs:
            out.close()
            out.cancel_join_thread()
        self._workers, self._outs = [], []

    def __enter__(self) -> InTurn[T]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _next(out: Any, worker: Any) -> bytes:
    """The next message from one process, waiting as long as it is alive."""
    while True:
        try:
            return out.get(timeout=_POLL_S)
        except queue.Empty:
            if not worker.is_alive():
                try:  # it may have finished just now
                    return out.get(timeout=_POLL_S)
                except queue.Empty:
                    raise ProducerDied(f"process {worker.name} ended (exit code {worker.exitcode}) without its "
                                       "items: killed, or out of memory?") from None
