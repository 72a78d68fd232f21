"""One sequence produced by several processes in turn: process ``w`` of ``n`` produces items ``w``, ``w + n``, ...
and they come back merged in order, as one process producing all of them would give them.

Threads would not do: segmenting a frame is mostly short numpy calls that hold Python's lock. Each process keeps to
one BLAS thread, because with one process per core OpenBLAS's idle threads spin on the cores the others need
(measured: two processes perceiving every other frame of a replay gave 15 frames/s with OpenBLAS's two threads
each, 28 with one). The processes are forked from a server process that has imported the producer's module once
(``forkserver``: a fork of a process without threads is safe, and a process of its own need not import numpy,
scipy and open3d again, about 3 s); where there is no forkserver they are spawned. As with any multiprocessing,
the processes import the caller's main script again: a script that starts them must guard its work with
``if __name__ == "__main__":``.

Each process writes to a pipe of its own, whose other end only the consumer holds: a process that dies reads as
the pipe's end (never a hang), and a consumer that dies breaks the pipe, which ends the process.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import traceback
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from kbrec._errors import KbrecError

__all__ = ["InTurn", "ProducerDied", "start_server", "processes_for", "MAX_PROCESSES"]

T = TypeVar("T")

MAX_PROCESSES = 8
"""Processes at most when one per core is asked for."""

_DONE = b"done"


class ProducerDied(KbrecError, RuntimeError):
    """A producing process ended without its items or an error: killed, out of memory, or it could not start."""


def processes_for(asked: int) -> int:
    """The processes to run: ``asked`` (0 or more), or for -1 one per core this process may use (at most
    :data:`MAX_PROCESSES`; none on a single core, where they would only take turns with the consumer), as
    scikit-learn's ``n_jobs=-1``."""
    if asked == -1:
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - platforms without affinity
            cores = os.cpu_count() or 1
        return min(cores, MAX_PROCESSES) if cores > 1 else 0
    if asked < 0:
        raise ValueError(f"workers must be 0 (all in this process) or more, or -1 (one per core); got {asked}")
    return int(asked)


def _context(module: str) -> Any:
    """The processes' start method: forkserver, with ``module`` imported once in the server (multiprocessing's
    preload list is one per Python process: it is set here, and takes effect when the server starts)."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([module])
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


def _raised(exc: BaseException) -> bytes:
    """An exception as the consumer will raise it: with the producer's traceback as a note, and as a RuntimeError
    of its text where it does not survive pickling (an exception whose constructor takes other arguments)."""
    text = "".join(traceback.format_exception(exc))
    try:
        exc.add_note(f"raised in a producing process (pid {os.getpid()}):\n{text}")
        message = pickle.dumps(("raised", exc), protocol=pickle.HIGHEST_PROTOCOL)
        pickle.loads(message)
        return message
    except Exception:
        return pickle.dumps(("raised", RuntimeError(f"in a producing process (pid {os.getpid()}): {text}")))


def _produce(produce: Callable[[Any, int, int], Iterable[Any]], job: Any, share: int, shares: int,
             out: Any) -> None:
    """A producing process: every item pickled here (an item that does not pickle is an error the consumer sees),
    then ``_DONE``; an exception is sent in place of the item it prevented. Ends when the consumer is gone."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    try:
        try:
            for item in produce(job, share, shares):
                out.send_bytes(pickle.dumps(("item", item), protocol=pickle.HIGHEST_PROTOCOL))
            last = _DONE
        except (BrokenPipeError, ConnectionResetError):
            return  # the consumer has gone: nobody needs the rest
        except BaseException as exc:  # everything reaches the consumer, which raises it at its place
            last = _raised(exc)
        out.send_bytes(last)
    except (BrokenPipeError, ConnectionResetError):
        pass
    finally:
        out.close()


class InTurn(Iterator[T]):
    """The items of ``produce(job, share, processes)`` for share 0 ... processes - 1, each in its own process,
    taken in turn: the first item of share 0, the first of share 1, ..., the second of share 0, ...

    The processes start when it is made (the first ones wait for the server, see :func:`start_server`) and work
    ahead of the consumer as far as their pipes hold; :meth:`close` (or leaving a ``with`` block) ends them and
    must be called, whether all items were read or not. ``produce`` is a module-level function and ``job`` pickles
    (both are sent to the processes). The sequence ends at the first share that has no item at its turn. An
    exception a share raises is raised here at its place, with the producer's traceback as a note.

    Raises
    ------
    ProducerDied
        (From iterating.) A process ended without its items or an exception: killed, out of memory, or it failed
        to start (its error is then on standard error).
    """

    def __init__(self, produce: Callable[[Any, int, int], Iterable[T]], job: Any, processes: int) -> None:
        if processes < 1:
            raise ValueError(f"processes must be at least 1; got {processes}")
        ctx = _context(produce.__module__)
        self._pipes: list[Any] = []
        self._workers: list[Any] = []
        self._turn, self._ended = 0, False
        try:
            for w in range(processes):
                reader, writer = ctx.Pipe(duplex=False)
                worker = ctx.Process(target=_produce, args=(produce, job, w, processes, writer), daemon=True,
                                     name=f"kbrec-{produce.__name__}-{w}")
                self._pipes.append(reader)
                self._workers.append(worker)
                worker.start()
                writer.close()  # only the process holds it now: its end is the pipe's end
        except BaseException:
            self.close()
            raise

    def __next__(self) -> T:
        if self._ended:
            raise StopIteration
        w = self._turn % len(self._workers)
        try:
            message = self._pipes[w].recv_bytes()
        except (EOFError, OSError):
            self._ended = True
            worker = self._workers[w]
            worker.join(timeout=5)
            why = ("it failed to start or stopped on an error of its own (see standard error above)"
                   if worker.exitcode == 1 else "killed, or out of memory?")
            raise ProducerDied(f"process {worker.name} ended (exit code {worker.exitcode}) without its items: {why}; "
                               "fewer processes (workers) may help") from None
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
        for pipe in self._pipes:
            pipe.close()  # a process blocked on its pipe gets a broken pipe and ends
        for w in self._workers:
            if w.is_alive():
                w.terminate()
        for w in self._workers:
            if w.pid is not None:
                w.join()
        self._workers, self._pipes = [], []

    def __enter__(self) -> InTurn[T]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
