"""Replay a bag through the online world model: each PointCloud2 (or Detection3DArray) frame is perceived and
anchored in turn, with the camera pose from tf or from levelling, and the anchors after each frame are written as
``vision_msgs/Detection3DArray`` on ``/kbrec/detections`` and ``visualization_msgs/MarkerArray`` on
``/kbrec/markers`` into an output bag, at the bag times of the frames they came from."""

from __future__ import annotations

import contextlib
import pickle
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from kbrec._errors import KbrecError
from kbrec._processes import InTurn, processes_for, start_server
from kbrec.anchoring import Anchor, AnchorMatcher, DetectionError, World, WorldParams
from kbrec.domain import DomainModel
from kbrec.geometry import Supports
from kbrec.perception import PointCloudRecognizer, SegmentationParams, default_params
from kbrec.ros._bag import InputBag, OutputBag
from kbrec.ros._errors import BagError
from kbrec.ros._markers import anchor_markers
from kbrec.ros._perception import LEVEL_FRAME, PerceptionJob, Seen, perceive_frames, perceive_share
from kbrec.ros._typestore import DETECTION3D_ARRAY, MARKER_ARRAY, POINTCLOUD2, TF_MESSAGE
from kbrec.ros._vision import anchors_to_detections

__all__ = ["replay_bag", "ReplayReport", "DETECTIONS_TOPIC", "MARKERS_TOPIC", "LEVEL_FRAME", "STAGES"]

DETECTIONS_TOPIC, MARKERS_TOPIC = "/kbrec/detections", "/kbrec/markers"
STAGES = ("decoding", "segmentation", "local recognition", "world model", "writing", "other")
"""Where a replay's time goes: reading the bag and converting messages; segmenting clouds; the point recogniser
(these three in the perception processes, when there are any); anchoring and the CRF; the output messages; and
the rest of the replay loop (tf and the camera pose when perceiving here, progress, closing the output bag)."""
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
        Seconds per stage of :data:`STAGES`, summed over the frames wherever they ran: with perception processes
        the first three ran side by side in them, and add up to more than their share of ``seconds``.
    waiting : float
        Seconds the replay loop waited for the perception processes' next frame (0 without them: see ``workers``):
        their start, the first frames, and what they do besides the three stages they measure (tf, the camera's
        view, sending each frame over).
    workers : int
        Perception processes (0: the clouds were perceived in the replaying process).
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
    waiting: float = 0.0
    workers: int = 0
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
            def per(stages: tuple[str, ...]) -> str:
                return ", ".join(f"{s} {1000 * self.stages[s] / self.frames:.0f} ms" for s in stages if self.stages.get(s))

            if self.workers:
                lines.append(f"  per frame in {self.workers} perception processes side by side: {per(STAGES[:3])}")
                lines.append(f"  per frame here: {per(STAGES[3:])}, waiting for perception "
                             f"{1000 * self.waiting / self.frames:.0f} ms")
            else:
                lines.append(f"  per frame: {per(STAGES)}")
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


class _Tally:
    """What the replay loop counts: frames fed and passed over, notes, seconds per stage, the last retired."""

    def __init__(self, where: str, world_frame: str | None) -> None:
        self.world_frame = world_frame
        self.frames = self.skipped = 0
        self.notes: Counter[str] = Counter()
        self.stages = dict.fromkeys(STAGES, 0.0)
        self.waiting = 0.0  # for the perception processes
        self.retired: tuple[str, ...] = ()  # anchors the last frame retired
        self.where = where  # "BAG: topic T", for errors


def replay_bag(bag: str | Path, domain: DomainModel, model: Any = None, *, local: Any = None,
               output: str | Path | None = None, storage: str = "sqlite3", cloud_topic: str | None = None,
               detections_topic: str | None = None, tf: bool = False, world_frame: str | None = None,
               up: tuple[float, float, float] | None = None, params: SegmentationParams | None = None,
               matcher: AnchorMatcher | None = None, world_params: WorldParams | None = None,
               progress: Callable[[int], None] | None = None, on_total: Callable[[int], None] | None = None,
               workers: int = 0) -> ReplayReport:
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
    workers : int, default=0
        Processes that read, segment and describe the clouds, each every ``workers``-th frame, while this one
        runs the world model; -1: one per core this process may use (at most 8, none on a single core; ``kbrec
        replay``'s default); 0: everything here. The anchors are the same either way, except that each process
        tracks the table over its own frames (see :func:`kbrec.ros.perceive_frames`). The processes import the
        calling script again, as any multiprocessing does: guard its work with ``if __name__ == "__main__":``.
        Detections are always read here (there is nothing to share out).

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
    processes = processes_for(workers)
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
        start_time = src.start_time
    job = PerceptionJob(bag=bag, topic=topic, kind=kind, tf_topics=tuple(tf_topics), domain=domain, params=params,
                        local=local, tf=tf, world_frame=world_frame)
    processes = processes if kind == "cloud" else 0
    if processes:
        start_server(perceive_share.__module__)  # its imports overlap the world's set-up (at the first replay)
    world = (World.for_domain(domain, model, params=world_params) if matcher is None
             else World(domain, model, matcher=matcher, params=world_params))
    frames = perceive_frames(job) if processes == 0 else _in_processes(job, processes)
    with contextlib.closing(frames):
        if on_total is not None:
            on_total(total)
        tally = _Tally(f"{bag}: topic {topic}", world_frame)
        start = time.perf_counter()
        with out if out is not None else contextlib.nullcontext():
            if out is not None:
                out.declare(DETECTIONS_TOPIC, DETECTION3D_ARRAY)
                out.declare(MARKERS_TOPIC, MARKER_ARRAY)
            _loop(frames, start_time, processes == 0, tally, world, domain, out, progress)
            if tally.frames == 0:
                raise BagError(f"{bag}: none of the {tally.skipped} frames on {topic} could be placed in the world: "
                               f"{next(iter(tally.notes), 'no transform')}. Check that /tf connects the sensor's frame "
                               "to the world frame (give it with --world-frame), or level the clouds with --up")
        seconds = time.perf_counter() - start
    here = ("world model", "writing") if processes else STAGES[:-1]
    tally.stages["other"] = max(0.0, seconds - tally.waiting - sum(tally.stages[s] for s in here))
    epoch = datetime.fromtimestamp(start_time / 1e9, tz=timezone.utc)
    return ReplayReport(bag=bag, topic=topic, kind=kind, frames=tally.frames, skipped=tally.skipped, seconds=seconds,
                        stages=tally.stages, waiting=tally.waiting, workers=processes, anchors=tuple(world.anchors()),
                        support=world.support, world_frame=tally.world_frame or LEVEL_FRAME,
                        output=None if out is None else out.path, written=dict(out.counts) if out is not None else {},
                        notes=dict(tally.notes), epoch=epoch)


def _in_processes(job: PerceptionJob, processes: int) -> InTurn[Seen]:
    try:
        return InTurn(perceive_share, job, processes)
    except (pickle.PicklingError, TypeError, AttributeError) as exc:  # what pickle raises on what it cannot send
        raise KbrecError(f"the perception processes cannot be sent this replay's domain or point recogniser "
                         f"({type(exc).__name__}: {exc}); replay in one process: workers=0 (kbrec replay "
                         "--workers 0)") from None


def _loop(frames: Iterator[Seen], start_time: int, in_process: bool, tally: _Tally, world: World,
          domain: DomainModel, out: OutputBag | None, progress: Callable[[int], None] | None) -> None:
    """Feed every perceived frame to the world, writing the anchors after each."""
    while True:
        tick = time.perf_counter()
        seen = next(frames, None)
        waited = time.perf_counter() - tick
        if seen is None:
            return
        for stage, seconds in seen.seconds.items():
            tally.stages[stage] += seconds
        if not in_process:  # here, the wait was the perceiving: its stages say where it went
            tally.waiting += waited
        if seen.perceived is None:
            tally.skipped += 1
            tally.notes[seen.note] += 1
        else:
            _observe(seen, start_time, tally, world)
            if tally.world_frame is None:
                tally.world_frame = seen.frame
            tick = time.perf_counter()
            if out is not None:
                _write(out, world, tally, domain, seen.stamp or seen.bag_time, seen.bag_time)
            tally.stages["writing"] += time.perf_counter() - tick
        if progress is not None:
            progress(1)


def _observe(seen: Seen, start_time: int, tally: _Tally, world: World) -> None:
    perceived = seen.perceived
    assert perceived is not None
    tick = time.perf_counter()
    try:
        result = world.observe(perceived.detections, perceived.camera, timestamp=(seen.bag_time - start_time) / 1e9)
    except DetectionError as exc:
        raise BagError(f"{tally.where}, message {seen.index}: {exc}") from None
    tally.stages["world model"] += time.perf_counter() - tick
    tally.frames += 1
    tally.notes.update(set(perceived.notes) | set(result.notes))
    tally.retired = result.retired


def _write(out: OutputBag, world: World, tally: _Tally, domain: DomainModel, stamp: int, bag_time: int) -> None:
    """The world's anchors after a frame, as detections and as markers (the frame's retired anchors deleted)."""
    anchors = world.anchors()
    frame = tally.world_frame or LEVEL_FRAME
    out.write(DETECTIONS_TOPIC, DETECTION3D_ARRAY, anchors_to_detections(anchors, frame_id=frame, stamp=stamp), bag_time)
    markers = anchor_markers(anchors, tally.retired, class_names=domain.class_names, frame_id=frame, stamp=stamp)
    out.write(MARKERS_TOPIC, MARKER_ARRAY, markers, bag_time)
