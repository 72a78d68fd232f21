"""The waiter robot's story, frame by frame: one restaurant table it has never seen, rendered from stops around it,
segmented, recognised locally, anchored and recognised jointly, with the ground truth kept for the report."""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kbrec.anchoring import Anchor, FrameResult, World
from kbrec.domain import DomainModel
from kbrec.perception import render_scene
from kbrec._random import RandomState, check_random_state
from kbrec.scenes import SceneBatch
from kbrec.simulation._waiter import WaiterModels, _frame_detections, waiter_cameras
from kbrec.synth import SceneGenerator

__all__ = ["FrameRecord", "WaiterStory", "tell_waiter_story"]


@dataclass(frozen=True)
class FrameRecord:
    """What one frame did: detections, what they were recognised as, and the world model around them."""

    index: int
    timestamp: float
    detections: int
    recognised: tuple[tuple[str, str, float], ...]  # (anchor id, class, probability) per detection
    context: int  # anchors out of view that joined the scene graph
    anchors: int  # anchors the world holds after the frame
    new: int
    retired: int
    milliseconds: float

    def format(self) -> str:
        counts = Counter(c for _, c, _ in self.recognised)
        seen = ", ".join(f"{n} {c}" for c, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))) or "nothing"
        return (f"frame {self.index + 1:>2}: {self.detections:>2} detections -> {seen}; {self.context} out-of-view "
                f"anchors as context, {self.anchors} anchors ({self.new} new, {self.retired} retired), "
                f"{self.milliseconds:.1f} ms")


@dataclass
class WaiterStory:
    """A table, the world model built from it, and per scored detection the true class and both answers."""

    batch: SceneBatch
    world: World
    frames: list[FrameRecord]
    truth: NDArray[np.int64]       # true class of every detection that matched a true object
    full: NDArray[np.int64]        # the full system's class for it (CRF + anchoring + local confidences)
    local: NDArray[np.int64]       # the local point recogniser's own class for it
    owner: dict[str, str]          # anchor id -> id of the true object most of its detections came from
    pictures: list[dict[str, Any]] = field(default_factory=list)  # frames for plot_frame

    def accuracy(self, which: str) -> float:
        predicted = {"full": self.full, "local": self.local}[which]
        return float(np.mean(predicted == self.truth)) if len(self.truth) else float("nan")

    def true_anchors(self) -> list[Anchor]:
        """The table's true objects as anchors of their true class (for asking the same questions of the truth)."""
        b = self.batch
        names = b.class_names
        p = b.primitives
        out = []
        for i in range(int(b.node_ptr[1])):
            name = names[int(b.labels[i])]
            dist = {n: float(n == name) for n in names}
            out.append(Anchor(id=str(b.object_ids[i]), class_name=name, probability=1.0, distribution=dist,
                              centroid=tuple(map(float, p.centroid[i])), extents=tuple(map(float, p.extents[i])),
                              axes=tuple(tuple(map(float, r)) for r in p.axes[i])))
        return out


def tell_waiter_story(domain: DomainModel, models: WaiterModels, *, stops: int = 8, random_state: RandomState = 7,
                      pictures: tuple[int, ...] = (0, 3, 7),
                      on_frame: Callable[[FrameRecord], None] | None = None) -> WaiterStory:
    """Drive the robot around one new synthetic table (generated with ``random_state``, unseen in training) with
    ``stops`` frames; ``on_frame`` hears about every frame as it is done."""
    rng = check_random_state(random_state)
    batch = SceneGenerator(domain, random_state=rng).sample(1)
    names = domain.class_names
    world = World(domain, models.crf_local, matcher=models.matcher)
    frames, truth, full, local, shots = [], [], [], [], []
    votes: dict[str, Counter] = defaultdict(Counter)
    for f, camera in enumerate(waiter_cameras(batch, 0, stops, rng)):
        frame = render_scene(batch, domain, camera, scene=0, random_state=rng)
        det, labels = _frame_detections(frame, models, batch, 0, rng)
        result: FrameResult = world.observe(det, camera, timestamp=2.0 * f)
        for o in result.objects:
            if det.truth is not None and det.truth[o.detection]:
                votes[o.anchor_id][str(det.truth[o.detection])] += 1
            if labels[o.detection] >= 0:
                truth.append(int(labels[o.detection]))
                full.append(names.index(o.class_name))
                local.append(int(np.argmax(det.confidence[o.detection])) if det.confidence is not None else -1)
        record = FrameRecord(f, result.timestamp, len(det),
                             tuple((o.anchor_id, o.class_name, o.probability) for o in result.objects),
                             len(result.context), len(world), len(result.created), len(result.retired),
                             1000 * result.seconds)
        frames.append(record)
        if f in pictures:
            shots.append({"index": f, "anchors": world.anchors(), "result": result, "camera": camera,
                          "support": world.support,
                          "truth": {o.anchor_id: names[labels[o.detection]] if labels[o.detection] >= 0 else None
                                    for o in result.objects}})
        if on_frame is not None:
            on_frame(record)
    owner = {a: c.most_common(1)[0][0] for a, c in votes.items()}
    return WaiterStory(batch, world, frames, np.array(truth, np.int64), np.array(full, np.int64),
                       np.array(local, np.int64), owner, shots)
