"""The perception half of a replay: a bag's frames read, decoded, placed (tf or levelling) and perceived, in order,
as the world model's input.

It is kept apart from the world model so that it can run in other processes (:class:`kbrec._processes.InTurn`): a
640x480 cloud takes about 55 ms to read and segment and the world model about 10 ms, so two processes perceiving
every other frame each keep up with a camera that one process alone does not. A share of the frames (every
``shares``-th from ``share``) is what one process perceives; all shares together are the frames of one process
alone, with one difference, said in :func:`perceive_frames`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from kbrec.domain import DomainModel
from kbrec.perception import SegmentationParams, retain_freed_memory
from kbrec.ros._bag import InputBag
from kbrec.ros._errors import BagError, MessageError
from kbrec.ros._frames import Perceived, perceive_cloud, perceive_detections
from kbrec.ros._pointcloud import CloudArrays, cloud_from_msg
from kbrec.ros._tf import WORLD_FRAMES, TransformBuffer
from kbrec.ros._typestore import header_ns

__all__ = ["PerceptionJob", "Seen", "perceive_frames", "perceive_share", "LEVEL_FRAME"]

LEVEL_FRAME = "kbrec_level"
"""The world frame of clouds levelled without tf: z up, the floor (or support) found in each frame below."""


@dataclass(frozen=True, kw_only=True)
class PerceptionJob:
    """What perceiving a bag's frames takes (sent whole to each perception process: all of it pickles).

    Attributes
    ----------
    bag : Path
    topic : str
        The topic replayed.
    kind : {"cloud", "detections"}
        PointCloud2 or Detection3DArray.
    tf_topics : tuple of str
        The bag's tf topics, read when ``tf``.
    domain : DomainModel
    params : SegmentationParams
    local : PointCloudRecognizer or None
    tf : bool
        Place each frame with the bag's tf (else clouds are levelled, detections taken in their own frame).
    world_frame : str or None
        With ``tf``: the world frame (default ``map``, else ``odom``).
    """

    bag: Path
    topic: str
    kind: str
    tf_topics: tuple[str, ...]
    domain: DomainModel
    params: SegmentationParams
    local: Any = None
    tf: bool = False
    world_frame: str | None = None


@dataclass(frozen=True, kw_only=True)
class Seen:
    """One frame of the replayed topic, perceived or passed over.

    Attributes
    ----------
    index : int
        The frame's number on its topic.
    bag_time : int
        When the bag recorded it, ns.
    stamp : int
        Its header's stamp, ns.
    frame : str
        The frame its detections are in: tf's world frame, :data:`LEVEL_FRAME` for a levelled cloud, or the
        detections' own frame.
    perceived : Perceived or None
        None: passed over, because tf did not yet connect its frame to the world frame (``note`` says so).
    note : str
    seconds : dict of str to float
        Wall time per stage where it was perceived: "decoding" (reading the bag up to it and converting it),
        "segmentation", "local recognition".
    """

    index: int
    bag_time: int
    stamp: int
    frame: str
    perceived: Perceived | None
    note: str = ""
    seconds: dict[str, float] = field(default_factory=dict)


class _Placing:
    """Where frames go: the tf buffer and the world frame, chosen at the first frame tf connects to one."""

    def __init__(self, job: PerceptionJob) -> None:
        self.tf = job.tf
        self.buffer = TransformBuffer()
        self.world_frame = job.world_frame if job.tf else None

    @property
    def choosing(self) -> bool:
        """Whether the world frame is still to be chosen (every frame counts for that, not only a share's)."""
        return self.tf and self.world_frame is None

    def caught_up(self, stamp: int) -> bool:
        """Whether tf has a transform as new as ``stamp`` (or none that moves), so that a frame of that time can be
        placed as tf2 would place it, between the transforms around it."""
        return self.buffer.latest is None or self.buffer.latest >= stamp

    def transform(self, frame_id: str, stamp: int) -> tuple[np.ndarray | None, str]:
        """(sensor-to-world transform at ``stamp``, or None when there is none yet; why not)."""
        world = self.world_frame or self.buffer.world_frame()
        matrix = self.buffer.lookup(world, frame_id, stamp) if world else None
        if matrix is None:
            return None, f"passed over: no transform yet from {frame_id} to {world or ' or '.join(WORLD_FRAMES)}"
        self.world_frame = world  # kept from the first frame that has one
        return matrix, ""


@dataclass(kw_only=True)
class _Frame:
    """A frame of the replayed topic, read and decoded, waiting to be placed: a share's own frame (``cloud`` or
    ``msg`` to perceive), or, while the world frame is being chosen, another share's (only its frame and time)."""

    index: int
    bag_time: int
    stamp: int
    frame_id: str
    own: bool
    msg: Any = None
    cloud: CloudArrays | None = None
    decoding: float = 0.0


def _read(msg: Any, job: PerceptionJob, *, index: int, bag_time: int, own: bool, where: str) -> _Frame:
    tick = time.perf_counter()
    try:
        if job.kind == "cloud" and own:
            cloud = cloud_from_msg(msg)
            return _Frame(index=index, bag_time=bag_time, stamp=cloud.stamp, frame_id=cloud.frame_id.lstrip("/"),
                          own=own, cloud=cloud, decoding=time.perf_counter() - tick)
        return _Frame(index=index, bag_time=bag_time, stamp=header_ns(msg.header),
                      frame_id=str(msg.header.frame_id).lstrip("/"), own=own, msg=msg,
                      decoding=time.perf_counter() - tick)
    except MessageError as exc:
        raise BagError(f"{where}: {exc}; the message is malformed (check the driver that wrote it)") from None


def perceive_frames(job: PerceptionJob, share: int = 0, shares: int = 1) -> Iterator[Seen]:
    """The frames of ``job.topic`` numbered ``share``, ``share + shares``, ... perceived, in order. What
    perception warns of (a cloud thinned, say) comes as the frame's notes.

    With tf, a frame is placed at its header's time, between the transforms around it (see
    :class:`~kbrec.ros.TransformBuffer`): it waits until the bag has given a transform at least as new, or the
    next frame of the topic, or the bag ends, whichever comes first.

    The shares of one bag together give what a single share gives, frame for frame, except that a tabletop cloud's
    table is tracked from the share's previous frame (``shares`` frames back) rather than the previous one: the
    same plane, refitted on this frame's points either way (see :func:`kbrec.perception.segment`).

    Raises
    ------
    BagError
        A message that does not decode or convert, or damaged tf data; names the message.
    """
    placing = _Placing(job)
    support: np.ndarray | None = None  # the table top the share's last cloud was segmented on
    topics = [job.topic, *(job.tf_topics if job.tf else ())]

    def wanted(topic: str, index: int) -> bool:
        return topic != job.topic or index % shares == share or placing.choosing

    def place(frame: _Frame) -> Iterator[Seen]:
        """Perceive a share's own frame; another share's only helps choose the world frame."""
        nonlocal support
        if not frame.own:
            placing.transform(frame.frame_id, frame.stamp)
            return
        with warnings.catch_warnings(record=True) as caught:  # as notes, here or in a process of its own
            warnings.simplefilter("always")
            seen = _perceive(frame, job, placing, support, source=f"{job.bag.name}:{job.topic}#{frame.index}")
        if seen.perceived is not None:
            if caught:
                told = tuple(dict.fromkeys(str(w.message) for w in caught))
                seen = replace(seen, perceived=replace(seen.perceived, notes=seen.perceived.notes + told))
            support = seen.perceived.support_plane
        yield seen

    with InputBag(job.bag) as src:
        stream = src.messages(topics, wanted=wanted)
        index, decoding = -1, 0.0  # reading since the share's last frame: tf and the other shares' frames too
        waiting: _Frame | None = None  # a frame newer than tf's newest transform
        while True:
            tick = time.perf_counter()
            item = next(stream, None)
            decoding += time.perf_counter() - tick
            if item is None:
                if waiting is not None:
                    yield from place(waiting)
                return
            topic, bag_time, msg = item
            if topic != job.topic:
                try:
                    placing.buffer.add(msg, static=topic == "/tf_static")
                except MessageError as exc:
                    raise BagError(f"{job.bag}: topic {topic}: {exc}; the tf data is damaged") from None
                if waiting is not None and placing.caught_up(waiting.stamp):
                    yield from place(waiting)
                    waiting = None
                continue
            index += 1
            if waiting is not None:  # one frame ahead at most: a frame waits for tf no longer than this
                yield from place(waiting)
                waiting = None
            own = index % shares == share
            if not own and not placing.choosing:
                continue
            frame = _read(msg, job, index=index, bag_time=bag_time, own=own,
                          where=f"{job.bag}: topic {job.topic}, message {index}")
            if own:
                frame.decoding += decoding
                decoding = 0.0
            if job.tf and not placing.caught_up(frame.stamp):
                waiting = frame
            else:
                yield from place(frame)


def _perceive(frame: _Frame, job: PerceptionJob, placing: _Placing, support: np.ndarray | None, *,
              source: str) -> Seen:
    seconds = {"decoding": frame.decoding}
    transform, note = placing.transform(frame.frame_id, frame.stamp) if job.tf else (None, "")
    if note:
        return Seen(index=frame.index, bag_time=frame.bag_time, stamp=frame.stamp, frame="", perceived=None,
                    note=note, seconds=seconds)
    if job.kind == "cloud":
        assert frame.cloud is not None
        perceived = perceive_cloud(frame.cloud, job.domain, job.params, transform=transform, local=job.local,
                                   source=source, previous_support=support)
        seconds.update(perceived.seconds)
        name = LEVEL_FRAME
    else:
        tick = time.perf_counter()
        try:
            perceived = perceive_detections(frame.msg, job.domain, transform=transform)
        except MessageError as exc:
            raise BagError(f"{job.bag}: topic {job.topic}, message {frame.index}: {exc}") from None
        seconds["decoding"] += time.perf_counter() - tick
        name = frame.frame_id
    if job.tf:
        name = placing.world_frame or name
    return Seen(index=frame.index, bag_time=frame.bag_time, stamp=frame.stamp, frame=name, perceived=perceived,
                seconds=seconds)


def perceive_share(job: PerceptionJob, share: int, shares: int) -> Iterator[Seen]:
    """:func:`perceive_frames` in a perception process of its own, which segments frame after frame: its freed
    memory is kept for reuse (:func:`kbrec.perception.retain_freed_memory`)."""
    retain_freed_memory()
    return perceive_frames(job, share, shares)

