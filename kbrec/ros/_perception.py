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
from kbrec.ros._pointcloud import cloud_from_msg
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

    def transform(self, frame_id: str) -> tuple[np.ndarray | None, str]:
        """(sensor-to-world transform, or None when there is none yet; why not)."""
        world = self.world_frame or self.buffer.world_frame()
        matrix = self.buffer.lookup(world, frame_id) if world else None
        if matrix is None:
            return None, f"passed over: no transform yet from {frame_id} to {world or ' or '.join(WORLD_FRAMES)}"
        self.world_frame = world  # kept from the first frame that has one
        return matrix, ""


def _frame_id(msg: Any) -> str:
    return str(msg.header.frame_id).lstrip("/") if msg is not None else ""


def perceive_frames(job: PerceptionJob, share: int = 0, shares: int = 1) -> Iterator[Seen]:
    """The frames of ``job.topic`` numbered ``share``, ``share + shares``, ... perceived, in order. What
    perception warns of (a cloud thinned, say) comes as the frame's notes.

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

    with InputBag(job.bag) as src:
        stream = src.messages(topics, wanted=wanted)
        index, decoding = -1, 0.0  # reading since the share's last frame: tf and the other shares' frames too
        while True:
            tick = time.perf_counter()
            item = next(stream, None)
            decoding += time.perf_counter() - tick
            if item is None:
                return
            topic, bag_time, msg = item
            if topic != job.topic:
                try:
                    placing.buffer.add(msg)
                except MessageError as exc:
                    raise BagError(f"{job.bag}: topic {topic}: {exc}; the tf data is damaged") from None
                continue
            index += 1
            where = f"{job.bag}: topic {job.topic}, message {index}"
            if index % shares != share:
                if placing.choosing:  # the world frame is the first connected frame's, whichever share has it
                    placing.transform(_frame_id(msg))
                continue
            with warnings.catch_warnings(record=True) as caught:  # as notes, here or in a process of its own
                warnings.simplefilter("always")
                seen = _perceive(msg, job, placing, support, index=index, bag_time=bag_time, where=where,
                                 source=f"{job.bag.name}:{job.topic}#{index}", decoding=decoding)
            if caught and seen.perceived is not None:
                told = tuple(dict.fromkeys(str(w.message) for w in caught))
                seen = replace(seen, perceived=replace(seen.perceived, notes=seen.perceived.notes + told))
            if seen.perceived is not None:
                support = seen.perceived.support_plane
            decoding = 0.0
            yield seen


def _perceive(msg: Any, job: PerceptionJob, placing: _Placing, support: np.ndarray | None, *, index: int,
              bag_time: int, where: str, source: str, decoding: float) -> Seen:
    tick = time.perf_counter()
    try:
        if job.kind == "cloud":
            cloud = cloud_from_msg(msg)
            frame_id, stamp = cloud.frame_id.lstrip("/"), cloud.stamp
        else:
            frame_id, stamp = _frame_id(msg), header_ns(msg.header)
    except MessageError as exc:
        raise BagError(f"{where}: {exc}; the message is malformed (check the driver that wrote it)") from None
    seconds = {"decoding": decoding + time.perf_counter() - tick}
    transform, note = placing.transform(frame_id) if job.tf else (None, "")
    if note:
        return Seen(index=index, bag_time=bag_time, stamp=stamp, frame="", perceived=None, note=note, seconds=seconds)
    if job.kind == "cloud":
        perceived = perceive_cloud(cloud, job.domain, job.params, transform=transform, local=job.local, source=source,
                                   previous_support=support)
        seconds.update(perceived.seconds)
        frame = LEVEL_FRAME
    else:
        tick = time.perf_counter()
        try:
            perceived = perceive_detections(msg, job.domain, transform=transform)
        except MessageError as exc:
            raise BagError(f"{where}: {exc}") from None
        seconds["decoding"] += time.perf_counter() - tick
        frame = frame_id
    if job.tf:
        frame = placing.world_frame or frame
    return Seen(index=index, bag_time=bag_time, stamp=stamp, frame=frame, perceived=perceived, seconds=seconds)


def perceive_share(job: PerceptionJob, share: int, shares: int) -> Iterator[Seen]:
    """:func:`perceive_frames` in a perception process of its own, which segments frame after frame: its freed
    memory is kept for reuse (:func:`kbrec.perception.retain_freed_memory`)."""
    retain_freed_memory()
    return perceive_frames(job, share, shares)

