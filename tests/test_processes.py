"""One sequence from several processes in turn (kbrec._processes.InTurn): the order one process would give, errors
at their place, a producer that dies, and stopping early. The producers are real processes (forkserver)."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from kbrec._processes import InTurn, ProducerDied


def numbers(job: int, share: int, shares: int) -> Iterator[tuple[int, int]]:
    """(number, the process that made it) for the numbers below ``job`` of this share."""
    for i in range(share, job, shares):
        yield i, os.getpid()


def failing(job: int, share: int, shares: int) -> Iterator[int]:
    for i in range(share, 100, shares):
        if i == job:
            raise ValueError(f"no {i}")
        yield i


class _Unpicklable(Exception):
    def __init__(self) -> None:
        super().__init__("cannot travel")
        self.callback = lambda: None  # a lambda does not pickle


def unpicklable(job: int, share: int, shares: int) -> Iterator[int]:
    yield share
    raise _Unpicklable()


class _NeedsTwo(Exception):
    """Pickles, but does not unpickle: its constructor takes two arguments and ``args`` holds one."""

    def __init__(self, what: str, problems: list[str]) -> None:
        super().__init__(f"{what}: {problems}")


def unloadable(job: int, share: int, shares: int) -> Iterator[int]:
    yield share
    raise _NeedsTwo("ontology.owl", ["a", "b"])


def dying(job: int, share: int, shares: int) -> Iterator[int]:
    if share == 1:
        os._exit(3)  # as if killed: no exception, nothing said
    yield from range(share, 10, shares)


def forever(job: int, share: int, shares: int) -> Iterator[int]:
    i = share
    while True:
        yield i
        i += shares


@pytest.mark.parametrize("processes", [1, 2, 3])
def test_the_items_come_in_the_order_one_process_gives(processes: int) -> None:
    with InTurn(numbers, 10, processes) as items:
        got = list(items)
    assert [i for i, _ in got] == list(range(10))
    pids = {i % processes: set() for i in range(10)}
    for i, pid in got:
        pids[i % processes].add(pid)
    assert all(len(p) == 1 for p in pids.values())  # each share from one process ...
    assert len(set().union(*pids.values())) == processes and os.getpid() not in set().union(*pids.values())  # ... its own


def test_an_error_is_raised_at_its_place_after_the_items_before_it() -> None:
    got = []
    with InTurn(failing, 5, 2) as items, pytest.raises(ValueError, match="no 5"):
        for i in items:
            got.append(i)
    assert got == [0, 1, 2, 3, 4]


def test_an_error_that_does_not_pickle_arrives_as_its_text() -> None:
    with InTurn(unpicklable, 0, 2) as items:
        assert next(items) == 0 and next(items) == 1
        with pytest.raises(RuntimeError, match="_Unpicklable: cannot travel"):
            next(items)


def test_an_error_carries_the_producers_traceback_and_one_that_does_not_unpickle_its_text() -> None:
    with InTurn(failing, 1, 1) as items:
        assert next(items) == 0
        with pytest.raises(ValueError, match="no 1") as raised:
            next(items)
    notes = "".join(getattr(raised.value, "__notes__", []))
    assert "raised in a producing process" in notes and "in failing" in notes  # the producer's own frame
    with InTurn(unloadable, 0, 1) as items:
        assert next(items) == 0
        with pytest.raises(RuntimeError, match=r"_NeedsTwo: ontology.owl: \['a', 'b'\]"):
            next(items)


def test_a_producer_ends_when_its_consumer_dies(tmp_path) -> None:
    """A consumer killed outright (no close, no exception) leaves no producer behind: the broken pipe ends them."""
    import subprocess
    import sys

    script = tmp_path / "consumer.py"
    script.write_text(
        "import os, sys\n"
        "from kbrec._processes import InTurn\n"
        "from tests.test_processes import forever\n"
        "if __name__ == '__main__':\n"
        "    items = InTurn(forever, 0, 2)\n"
        "    next(items), next(items)\n"
        "    print(' '.join(str(w.pid) for w in items._workers), flush=True)\n"
        "    os._exit(9)\n")
    root = Path(__file__).resolve().parents[1]
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=root,
                         env={**os.environ, "PYTHONPATH": str(root)})
    pids = [int(p) for p in run.stdout.split()]
    assert run.returncode == 9 and len(pids) == 2, run.stderr

    def running(pid: int) -> bool:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
        except OSError:
            return False
        return state not in ("Z", "X")  # a zombie has ended; only its exit status is left

    deadline = time.monotonic() + 20
    while any(running(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(running(p) for p in pids)


def test_a_producer_that_dies_is_an_error_not_a_hang() -> None:
    with InTurn(dying, 0, 2) as items:
        assert next(items) == 0
        with pytest.raises(ProducerDied, match="exit code 3.*killed, or out of memory"):
            next(items)


def test_closing_early_ends_the_producers() -> None:
    items = InTurn(forever, 0, 2)
    workers = list(items._workers)
    assert [next(items) for _ in range(5)] == [0, 1, 2, 3, 4]
    start = time.perf_counter()
    items.close()
    assert time.perf_counter() - start < 10 and not any(w.is_alive() for w in workers)
    with pytest.raises(StopIteration):
        next(items)


def test_processes_must_be_at_least_one() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        InTurn(numbers, 3, 0)
