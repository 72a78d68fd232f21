"""A robot's named graph kept in step with its world model, frame by frame, through the world's change
subscription: what a planner reading the store sees is what the robot's world holds."""

from __future__ import annotations

import logging
from collections.abc import Callable

from kbrec._errors import KbrecError
from kbrec.anchoring import Change, World
from kbrec.writeback._store import StoreBackend, WriteReport
from kbrec.writeback._triples import WriteContext

__all__ = ["StoreMirror"]

log = logging.getLogger(__name__)


class StoreMirror:
    """Write ``world``'s anchors into ``store`` after every frame that changed one, at most once per ``interval``
    seconds of world time; each write replaces the robot's graph in one transaction.

    A store that is down or refuses a write does not stop the robot: the error is kept in ``last_error`` and logged,
    and the next changed frame writes again. Call ``flush()`` after the last frame (``interval`` may have held a
    write back) and ``close()`` to stop following.
    """

    def __init__(self, world: World, store: StoreBackend, context: WriteContext | None = None, *,
                 interval: float = 0.0) -> None:
        self.world, self.store = world, store
        self.context = context or WriteContext()
        self.interval = float(interval)
        self.last_report: WriteReport | None = None
        self.last_error: KbrecError | None = None
        self._frame: float | None = None      # timestamp of the frame whose changes arrive now
        self._written_at: float | None = None  # world time of the last successful write
        self._pending = False
        self._stop: Callable[[], None] = world.subscribe(self._changed)

    def _changed(self, change: Change) -> None:
        if change.timestamp == self._frame:
            return  # one write per frame: the world is complete when its first change is announced
        self._frame = change.timestamp
        self._pending = True
        if self._written_at is None or change.timestamp - self._written_at >= self.interval:
            self.flush()

    def flush(self) -> WriteReport | None:
        """Write now if a change has not been written yet; returns the write's report, or None."""
        if not self._pending:
            return None
        try:
            self.last_report = self.store.write(self.world.anchors(), self.world.domain, self.context,
                                                support=self.world.support)
        except KbrecError as exc:
            self.last_error = exc
            log.warning("world not written to the store (will retry after the next changed frame): %s", exc)
            return None
        self._pending, self._written_at, self.last_error = False, self._frame, None
        return self.last_report

    def close(self) -> None:
        """Stop following the world (a pending write is not made; call ``flush()`` first for that)."""
        self._stop()

    def __enter__(self) -> StoreMirror:
        return self

    def __exit__(self, *exc: object) -> None:
        self.flush()
        self.close()
