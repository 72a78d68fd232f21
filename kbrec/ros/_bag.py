"""Reading and writing rosbag2 bags with rosbags, in both storage formats (sqlite3 and MCAP).

An input bag is only read (rosbags opens sqlite3 databases immutable). An output bag is written into a temporary
folder beside its target and renamed into place once complete and on disk, so that a failure, or a process killed
mid-way, leaves no half bag under the target's name (at most a ``.NAME.*.tmp`` folder beside it).
"""

from __future__ import annotations

import os
import secrets
import shutil
import sqlite3
import struct
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.serde import SerdeError

from kbrec.ros._errors import BagError
from kbrec.ros._typestore import bag_typestore, typestore

__all__ = ["InputBag", "OutputBag", "STORAGES"]

STORAGES = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
"""The rosbag2 storage formats kbrec writes (and reads)."""

BAG_VERSION = 8
"""rosbag2 metadata version written: 8 keeps the QoS profiles as a string, as the distributions before Jazzy do."""

try:  # rosbags reads sqlite3 bags through apsw; its errors are not ReaderErrors
    import apsw

    _DB_ERRORS: tuple[type[BaseException], ...] = (apsw.Error, sqlite3.Error)
except ImportError:  # pragma: no cover
    _DB_ERRORS = (sqlite3.Error,)

# What rosbags raises on a damaged bag or message, besides its own ReaderError.
_READ_ERRORS = (ReaderError, SerdeError, OSError, ValueError, KeyError, IndexError, TypeError, AssertionError, struct.error,
                RecursionError, *_DB_ERRORS)


class InputBag:
    """A rosbag2 bag to read: its topics, and its messages decoded, in the order they were recorded.

    Parameters
    ----------
    path : str or Path
        The bag's folder (with ``metadata.yaml``) or one ``.db3`` or ``.mcap`` file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._reader: Reader | None = None
        self._store: Any = None

    def __enter__(self) -> InputBag:
        try:
            reader = Reader(self.path)
            reader.open()
        except FileNotFoundError as exc:
            what = "no metadata.yaml in the folder" if self.path.is_dir() else "no such file or folder"
            raise BagError(f"{self.path}: not a rosbag2 bag ({what}: {exc}); give the bag's folder (with "
                           "metadata.yaml) or its .db3 or .mcap file") from None
        except _READ_ERRORS as exc:
            raise BagError(f"{self.path}: not a readable rosbag2 bag ({type(exc).__name__}: {exc}); give the bag's "
                           "folder (with metadata.yaml) or its .db3 or .mcap file, as ros2 bag record wrote it") from None
        self._reader = reader
        self._store = bag_typestore(reader.connections)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    @property
    def reader(self) -> Reader:
        if self._reader is None:
            raise RuntimeError("open the bag first: with InputBag(path) as bag: ...")
        return self._reader

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type."""
        return {name: info.msgtype or "?" for name, info in self.reader.topics.items()}

    @property
    def start_time(self) -> int:
        """Nanoseconds: the earliest message's time."""
        return int(self.reader.start_time)

    def count(self, topic: str) -> int:
        info = self.reader.topics.get(topic)
        return int(info.msgcount) if info else 0

    def _listing(self) -> str:
        return ", ".join(f"{t} ({m})" for t, m in sorted(self.topics.items())) or "none"

    def topic(self, name: str | None, msgtype: str, option: str) -> str:
        """The topic to read: ``name`` when it exists with ``msgtype``, or the bag's only topic of that type.

        Raises
        ------
        BagError
            ``name`` is missing or of another type, or (without a name) the bag has none or several of the type.
        """
        topics = self.topics
        if name is not None:
            if name not in topics:
                raise BagError(f"{self.path}: no topic {name}; its topics: {self._listing()}. Give {option} with one "
                               f"of its {msgtype} topics")
            if topics[name] != msgtype:
                raise BagError(f"{self.path}: topic {name} holds {topics[name]}, not {msgtype}; give {option} with one "
                               f"of its {msgtype} topics (its topics: {self._listing()})")
            return name
        found = sorted(t for t, m in topics.items() if m == msgtype)
        if len(found) != 1:
            which = "no" if not found else f"{len(found)}"
            raise BagError(f"{self.path}: {which} {msgtype} topics; give {option} (its topics: {self._listing()})")
        return found[0]

    def messages(self, topics: Sequence[str], *,
                 wanted: Callable[[str, int], bool] | None = None) -> Iterator[tuple[str, int, Any]]:
        """(topic, bag time in ns, decoded message) for every message of ``topics``, in recorded order.

        ``wanted(topic, index)`` (``index``: the message's number on its topic) says which messages to decode; the
        others come with None in place of the message, read but not deserialised (a reader that takes every
        other frame of a topic skips the cost of the rest).

        Raises
        ------
        BagError
            A message that does not decode: names the topic and the message's number on it.
        """
        selected = set(topics)
        connections = [c for c in self.reader.connections if c.topic in selected]
        seen: dict[str, int] = {}
        stream = self.reader.messages(connections=connections)
        while True:
            try:
                conn, timestamp, raw = next(stream)
            except StopIteration:
                return
            except _READ_ERRORS as exc:
                raise BagError(f"{self.path}: cannot read on ({type(exc).__name__}: {exc}); the bag is damaged or "
                               "truncated (ros2 bag reindex may recover it)") from None
            index = seen.get(conn.topic, 0)
            seen[conn.topic] = index + 1
            if wanted is not None and not wanted(conn.topic, index):
                yield conn.topic, int(timestamp), None
                continue
            try:
                msg = self._store.deserialize_cdr(raw, conn.msgtype)
            except _READ_ERRORS as exc:
                raise BagError(f"{self.path}: topic {conn.topic}, message {index}: does not decode as {conn.msgtype} "
                               f"({type(exc).__name__}: {exc}); the message is damaged or was written with another "
                               "definition of its type") from None
            yield conn.topic, int(timestamp), msg


class OutputBag:
    """A rosbag2 bag to write, which appears under its name only once complete.

    Parameters
    ----------
    path : str or Path
        The bag's folder; it must not exist (kbrec never overwrites a bag).
    storage : {"sqlite3", "mcap"}, default="sqlite3"

    Examples
    --------
    >>> with OutputBag("out", storage="mcap") as bag:                 # doctest: +SKIP
    ...     bag.write("/kbrec/detections", DETECTION3D_ARRAY, message, timestamp)
    """

    def __init__(self, path: str | Path, *, storage: str = "sqlite3") -> None:
        if storage not in STORAGES:
            raise ValueError(f"storage not supported: {storage!r}; use 'sqlite3' or 'mcap'")
        self.path = Path(path)
        self.storage = storage
        self.counts: dict[str, int] = {}
        self._writer: Writer | None = None
        self._tmp: Path | None = None
        self._connections: dict[str, Any] = {}
        self.check_free()

    def check_free(self) -> None:
        """Raise BagError when something is already at the output's path."""
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f"{self.path}: already exists; kbrec never overwrites a bag: remove it or give another "
                           "output name (-o)")

    def __enter__(self) -> OutputBag:
        self.check_free()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.parent / f".{self.path.name}.{secrets.token_hex(4)}.tmp"
        self._tmp.mkdir()
        try:
            self._writer = Writer(self._tmp / self.path.name, version=BAG_VERSION,
                                  storage_plugin=STORAGES[self.storage])
            self._writer.open()
        except (WriterError, OSError) as exc:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise BagError(f"{self.path}: cannot write a bag there ({exc})") from None
        return self

    def declare(self, topic: str, msgtype: str) -> None:
        """Add a topic (a topic that is never written to is still listed in the bag)."""
        if topic not in self._connections:
            assert self._writer is not None, "write inside 'with OutputBag(...)'"
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=typestore())
            self.counts[topic] = 0

    def write(self, topic: str, msgtype: str, message: Any, timestamp: int) -> None:
        """Serialise ``message`` (of ``msgtype``) onto ``topic`` at bag time ``timestamp`` ns."""
        self.declare(topic, msgtype)
        assert self._writer is not None
        self._writer.write(self._connections[topic], int(timestamp), typestore().serialize_cdr(message, msgtype))
        self.counts[topic] += 1

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        writer, tmp = self._writer, self._tmp
        self._writer = self._tmp = None
        assert writer is not None and tmp is not None
        if exc_type is not None:
            writer.abort()
            shutil.rmtree(tmp, ignore_errors=True)
            return
        try:
            writer.close()
            done = tmp / self.path.name
            for f in done.iterdir():  # on disk before it gets its name
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
            self.check_free()
            os.rename(done, self.path)
            _fsync_dir(self.path.parent)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        tmp.rmdir()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory handles
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)
