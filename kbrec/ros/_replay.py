"""Replay a bag through the online world model: each PointCloud2 (or Detection3DArray) frame is perceived and
anchored in turn, with the camera pose from tf or from levelling, and the anchors after each frame are written as
``vision_msgs/Detection3DArray`` on ``/kbrec/detections`` and ``visualization_msgs/MarkerArray`` on
``/kbrec/markers`` into an output bag, at the bag times of the frames they came from."""

from __future__ import annotations

import contextlib
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from kbrec._errors import KbrecError
from kbrec.anchoring import Anchor, AnchorMatcher, DetectionError, World, WorldParams
from kbrec.domain import DomainModel
from kbrec.geometry import Supports
from kbrec.perception import PointCloudRecognizer, SegmentationParams, default_params
from kbrec.ros._bag import InputBag, OutputBag
from kbrec.ros._errors import BagError, MessageError
from kbrec.ros._frames import Perceived, perceive_cloud, perceive_detections
from kbrec.ros._markers import anchor_markers
from kbrec.ros._pointcloud import cloud_from_msg
from kbrec.ros._tf import WORLD_FRAMES, TransformBuffer
from kbrec.ros._typestore import DETECTION3D_ARRAY, MARKER_ARRAY, POINTCLOUD2, TF_MESSAGE, header_ns
from kbrec.ros._vision import anchors_to_detections

__all__ = ["replay_bag", "ReplayReport", "DETECTIONS_TOPIC", "MARKERS_TOPIC", "LEVEL_FRAME", "STAGES"]

DETECTIONS_TOPIC, MARKERS_TOPIC = "/kbrec/detections", "/kbrec/markers"
LEVEL_FRAME = "kbrec_level"
"""The world frame of clouds levelled without tf: z up, the floor (or support) found in each frame below."""
STAGES = ("decoding", "segmentation", "local recognition", "world model", "writing", "other")
"""Where a replay's time goes: reading the bag and converting messages; segmenting clouds; the point recogniser;
anchoring and the CRF; the output messages; and the rest (the camera pose, tf, progress, closing the output bag)."""
TF_TOPICS = ("/tf", "/tf_static")


@dataclass(frozen=True, kw_only=True)
class ReplayReport:
    """What a replay did.

    Attributes
    ----------
    bag : Path
    topic, kind : str
        The topic replayed and what it held: "cloud" (PointCloud2) or "detections" (Detection3DArray).
    frames : int
        Frames fed to the world model.
    skipped : int
        Frames passed over because tf did not yet connect their frame to the world frame.
    seconds : float
        Wall time of the replay loop, reading and writing included (not loading models or training the matcher).
    stages : dict of str to float
        Seconds per stage of :data:`STAGES`.
    anchors : tuple of Anchor
        What the world holds at the end.
    support : Supports
        The support surface the world fused (the table), for write-back.
    world_frame : str
        The frame the anchors are in.
    output : Path or None
    written : dict of str to int
        Messages written per output topic.
    notes : dict of str to int
        What perception and the world model said, with the number of frames that said it.
    epoch : datetime
        Wall-clock time of timestamp 0 of the anchors' times (the bag's first message).
    """

    bag: Path
    topic: str
    kind: str
    frames: int
    skipped: int
    seconds: float
    stages: dict[str, float]
    anchors: tuple[Anchor, ...]
    support: Supports
    world_frame: str
    output: Path | None = None
    written: dict[str, int] = field(default_factory=dict)
    notes: dict[str, int] = field(default_factory=dict)
    epoch: datetime = datetime(1970, 1, 1, tzinfo=timezone.utc)

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("nan")

    def format(self) -> str:
        """The summary ``kbrec replay`` prints."""
        kind = POINTCLOUD2 if self.kind == "cloud" else DETECTION3D_ARRAY
        skipped = f" ({self.skipped} more without a transform)" if self.skipped else ""
        lines = [f"replayed {self.frames} frames{skipped} of {self.topic} ({kind}) from {self.bag} in "
                 f"{self.seconds:.2f} s: {self.frames_per_second:.2f} frames/s"]
        if self.frames:
            per = ", ".join(f"{s} {1000 * self.stages[s] / self.frames:.0f} ms" for s in STAGES if self.stages.get(s))
            lines.append(f"  per frame: {per}")
        counts = Counter(a.class_name for a in self.anchors)
        listed = ", ".join(f"{n} {c}" for c, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))
        lines.append(f"  {len(self.anchors)} anchors in frame {self.world_frame}" + (f": {listed}" if listed else ""))
        if self.output is not None:
            topics = ", ".join(f"{n} on {t}" for t, n in self.written.items())
            lines.append(f"  wrote {self.output}: {topics}")
        return "\n".join(lines)


def _source(bag: InputBag, cloud_topic: str | None, detections_topic: str | None) -> tuple[str, str]:
    """("cloud" or "detections", topic): the topic asked for, else the bag's only PointCloud2 topic, else its only
    Detection3DArray topic."""
    if cloud_topic is not None:
        return "cloud", bag.topic(cloud_topic, POINTCLOUD2, "--cloud-topic")
    if detections_topic is not None:
        return "detections", bag.topic(detections_topic, DETECTION3D_ARRAY, "--detections-topic")
    types = list(bag.topics.values())
    if POINTCLOUD2 in types or DETECTION3D_ARRAY not in types:
        return "cloud", bag.topic(None, POINTCLOUD2, "--cloud-topic")
    return "detections", bag.topic(None, DETECTION3D_ARRAY, "--detections-topic")


def _check_models(domain: DomainModel, model: Any, local: Any) -> tuple[Any, Any]:
    """(world model, local point recogniser): a point recogniser given as the model gives confidences alone."""
    if isinstance(model, PointCloudRecognizer):
        if local is not None:
            raise KbrecError("the model is a point recogniser already; --local adds one to a CRF")
        model, local = None, model
    for what, m in (("model", model), ("point recogniser", local)):
        if m is not None and tuple(m.classes_) != domain.class_names:
            raise KbrecError(f"the {what} knows the classes {list(m.classes_)}, but the domain {domain.name} has "
                             f"{list(domain.class_names)}; train it on this domain's ontology")
    return model, local


class _Frames:
    """The replay's per-frame state: the tf buffer, the world frame once chosen, the counts and notes."""

    def __init__(self, bag: Path, topic: str, *, tf: bool, world_frame: str | None) -> None:
        self.bag, self.topic, self.tf = bag, topic, tf
        self.buffer = TransformBuffer()
        self.world_frame = world_frame
        self.index = self.frames = self.skipped = 0
        self.notes: Counter[str] = Counter()
        self.stages = dict.fromkeys(STAGES, 0.0)
        self.retired: tuple[str, ...] = ()  # anchors the last frame retired
        self.support_plane: np.ndarray | None = None  # the table top the last cloud was segmented on (tracked)

    def where(self) -> str:
        return f"{self.bag}: topic {self.topic}, message {self.index}"

    def transform(self, frame_id: str) -> tuple[np.ndarray | None, bool]:
        """(sensor-to-world transform or None, whether the frame can be used)."""
        if not self.tf:
            return None, True
        world = self.world_frame or self.buffer.world_frame()
        matrix = self.buffer.lookup(world, frame_id) if world else None
        if matrix is None:
            self.skipped += 1
            self.notes[f"passed over: no transform yet from {frame_id} to "
                        f"{world or ' or '.join(WORLD_FRAMES)}"] += 1
            return None, False
        self.world_frame = world  # kept from the first frame that has one
        return matrix, True


def replay_bag(bag: str | Path, domain: DomainModel, model: Any = None, *, local: Any = None,
               output: str | Path | None = None, storage: str = "sqlite3", cloud_topic: str | None = None,
               detections_topic: str | None = None, tf: bool = False, world_frame: str | None = None,
               up: tuple[float, float, float] | None = None, params: SegmentationParams | None = None,
               matcher: AnchorMatcher | None = None, world_params: WorldParams | None = None,
               progress: Callable[[int], None] | None = None, on_total: Callable[[int], None] | None = None) -> ReplayReport:
    """Run the online world model over a bag's frames and write the anchors after each frame into ``output``.

    Parameters
    ----------
    bag : str or Path
        A rosbag2 bag (folder, or one .db3 or .mcap file); only read.
    domain : DomainModel
    model : recogniser, optional
        A CRF (or local model) on the domain's features for joint recognition, or a point recogniser (its
        confidences alone); None uses a detector's hypotheses alone.
    local : PointCloudRecognizer, optional
        Gives each segment of a cloud the confidences the CRF uses.
    output : str or Path, optional
        The output bag (must not exist); written only when the replay succeeds.
    storage : {"sqlite3", "mcap"}, default="sqlite3"
        The output bag's storage format (the input's is recognised).
    cloud_topic, detections_topic : str, optional
        The topic to replay (at most one); by default the bag's only PointCloud2 topic, else its only
        Detection3DArray topic.
    tf : bool, default=False
        Take the sensor's pose from the bag's /tf and /tf_static (frames before tf connects them are passed over).
    world_frame : str, optional
        With ``tf``: the world frame (default ``map``, else ``odom``). Without: the name of the frame the anchors
        are written in (default ``kbrec_level`` for levelled clouds, the detections' own frame for detections).
    up : tuple of 3 floats, optional
        Without ``tf``: the sensor's rough up direction, to level each cloud on the floor or support
        (``(0, -1, 0)`` for a camera's optical frame).
    params : SegmentationParams, optional
        Default: the domain's (:func:`kbrec.perception.default_params`).
    matcher : AnchorMatcher, optional
        Default: one trained for the domain (about a second).
    world_params : WorldParams, optional
    progress : callable, optional
        Called with 1 after each frame.
    on_total : callable, optional
        Called once with the number of frames the topic holds, before the first.

    Returns
    -------
    ReplayReport

    Raises
    ------
    BagError
        Not a bag, a missing topic or one of another type, a message that does not decode or convert, no tf when
        ``tf`` is asked for, no frame connected to the world frame, or an output bag that exists. The input bag
        is unchanged and no output bag is written.
    """
    if storage not in ("sqlite3", "mcap"):
        raise ValueError(f"storage not supported: {storage!r}; use 'sqlite3' or 'mcap'")
    if cloud_topic is not None and detections_topic is not None:
        raise ValueError("give a cloud topic or a detections topic, not both")
    if tf and up is not None:
        raise ValueError("up levels clouds without tf; with tf the transforms say where up is")
    bag = Path(bag)
    model, local = _check_models(domain, model, local)
    out = OutputBag(output, storage=storage) if output is not None else None  # refuses an existing bag now
    params = default_params(domain) if params is None else params
    if up is not None:
        params = params.with_overrides(up=tuple(float(v) for v in up))
    with InputBag(bag) as src:
        kind, topic = _source(src, cloud_topic, detections_topic)
        tf_topics = [t for t in TF_TOPICS if src.topics.get(t) == TF_MESSAGE]
        if tf and not tf_topics:
            raise BagError(f"{bag}: tf was asked for (--tf), but the bag has no /tf or /tf_static topic of "
                           f"{TF_MESSAGE}; record them with the {kind}, or level the clouds with --up instead")
        total = src.count(topic)
        if total == 0:
            raise BagError(f"{bag}: topic {topic} holds no messages; nothing to replay")
        world = (World.for_domain(domain, model, params=world_params) if matcher is None  # after the bag's checks
                 else World(domain, model, matcher=matcher, params=world_params))
        if on_total is not None:
            on_total(total)
        state = _Frames(bag, topic, tf=tf, world_frame=world_frame)
        start = time.perf_counter()
        with out if out is not None else contextlib.nullcontext():
            if out is not None:
                out.declare(DETECTIONS_TOPIC, DETECTION3D_ARRAY)
                out.declare(MARKERS_TOPIC, MARKER_ARRAY)
            _loop(src, [topic, *(tf_topics if tf else [])], kind, state, world, domain, params, local, out, progress)
            if state.frames == 0:
                raise BagError(f"{bag}: none of the {state.skipped} frames on {topic} could be placed in the world: "
                               f"{next(iter(state.notes), 'no transform')}. Check that /tf connects the sensor's frame "
                               "to the world frame (give it with --world-frame), or level the clouds with --up")
        seconds = time.perf_counter() - start
        state.stages["other"] = max(0.0, seconds - sum(state.stages.values()))
        epoch = datetime.fromtimestamp(src.start_time / 1e9, tz=timezone.utc)
    frame = state.world_frame or LEVEL_FRAME
    return ReplayReport(bag=bag, topic=topic, kind=kind, frames=state.frames, skipped=state.skipped, seconds=seconds,
                        stages=state.stages, anchors=tuple(world.anchors()), support=world.support, world_frame=frame,
                        output=None if out is None else out.path, written=dict(out.counts) if out is not None else {},
                        notes=dict(state.notes), epoch=epoch)


def _loop(src: InputBag, topics: list[str], kind: str, state: _Frames, world: World, domain: DomainModel,
          params: SegmentationParams, local: Any, out: OutputBag | None, progress: Callable[[int], None] | None) -> None:
    """Feed every frame of ``topics[0]`` to the world (the others are tf), writing the anchors after each."""
    stream = src.messages(topics)
    while True:
        tick = time.perf_counter()
        item = next(stream, None)
        state.stages["decoding"] += time.perf_counter() - tick
        if item is None:
            return
        topic, stamp, msg = item
        if topic != state.topic:
            try:
                state.buffer.add(msg)
            except MessageError as exc:
                raise BagError(f"{src.path}: topic {topic}: {exc}; the tf data is damaged") from None
            continue
        perceived, frame_id, header_stamp = _perceive(msg, kind, state, domain, params, local)
        if perceived is not None:
            _observe(perceived, stamp - src.start_time, state, world)
            if state.world_frame is None:
                state.world_frame = frame_id
            tick = time.perf_counter()
            if out is not None:
                _write(out, world, state, domain, header_stamp or stamp, stamp)
            state.stages["writing"] += time.perf_counter() - tick
        state.index += 1
        if progress is not None:
            progress(1)


def _perceive(msg: Any, kind: str, state: _Frames, domain: DomainModel, params: SegmentationParams,
              local: Any) -> tuple[Perceived | None, str, int]:
    """(what the frame gave, or None when passed over; the frame name for anchors without tf; its header stamp)."""
    tick = time.perf_counter()
    try:
        if kind == "cloud":
            cloud = cloud_from_msg(msg)
            frame_id, header_stamp = cloud.frame_id, cloud.stamp
        else:
            frame_id, header_stamp = str(msg.header.frame_id).lstrip("/"), header_ns(msg.header)
    except MessageError as exc:
        raise BagError(f"{state.where()}: {exc}; the message is malformed (check the driver that wrote it)") from None
    state.stages["decoding"] += time.perf_counter() - tick
    transform, usable = state.transform(frame_id)
    if not usable:
        return None, frame_id, header_stamp
    if kind == "cloud":
        perceived = perceive_cloud(cloud, domain, params, transform=transform, local=local,
                                   source=f"{state.bag.name}:{state.topic}#{state.index}",
                                   previous_support=state.support_plane)
        state.support_plane = perceived.support_plane
        for stage, seconds in perceived.seconds.items():
            state.stages[stage] += seconds
        name = LEVEL_FRAME
    else:
        tick = time.perf_counter()
        try:
            perceived = perceive_detections(msg, domain, transform=transform)
        except MessageError as exc:
            raise BagError(f"{state.where()}: {exc}") from None
        state.stages["decoding"] += time.perf_counter() - tick
        name = frame_id
    return perceived, name, header_stamp


def _observe(perceived: Perceived, since_start: int, state: _Frames, world: World) -> None:
    tick = time.perf_counter()
    try:
        result = world.observe(perceived.detections, perceived.camera, timestamp=since_start / 1e9)
    except DetectionError as exc:
        raise BagError(f"{state.where()}: {exc}") from None
    state.stages["world model"] += time.perf_counter() - tick
    state.frames += 1
    state.notes.update(set(perceived.notes) | set(result.notes))
    state.retired = result.retired


def _write(out: OutputBag, world: World, state: _Frames, domain: DomainModel, stamp: int, bag_time: int) -> None:
    """The world's anchors after a frame, as detections and as markers (the frame's retired anchors deleted)."""
    anchors = world.anchors()
    frame = state.world_frame or LEVEL_FRAME
    out.write(DETECTIONS_TOPIC, DETECTION3D_ARRAY, anchors_to_detections(anchors, frame_id=frame, stamp=stamp), bag_time)
    markers = anchor_markers(anchors, state.retired, class_names=domain.class_names, frame_id=frame, stamp=stamp)
    out.write(MARKERS_TOPIC, MARKER_ARRAY, markers, bag_time)
