"""The simulated waiter robot: it drives around a restaurant table, turns to it from several places and sees part
of it each time. Every frame is rendered, segmented, described by the local point recogniser and fed to world
models configured as in the published ablation (Table I): local only, CRF with anchoring context, CRF with local
confidences, and the full system."""

from __future__ import annotations

import time
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kbrec._random import RandomState, check_random_state
from kbrec.anchoring import ObservationBank, Detections, FrameResult, World, WorldParams, train_crf, train_matcher
from kbrec.domain import DomainModel
from kbrec.evaluation import extractor_for
from kbrec.geometry import Camera, Supports
from kbrec.perception import (
    CloudError,
    PointCloudRecognizer,
    SegmentationParams,
    default_params,
    describe_segments,
    descriptor_graphs,
    match_truth,
    render_scene,
    rendered_objects,
    segment,
)
from kbrec.scenes import SceneBatch
from kbrec.synth import SceneGenerator

__all__ = ["WaiterModels", "train_waiter_models", "waiter_cameras", "simulate_waiter", "SimulationReport", "CONFIGS",
           "GAINS", "table_bootstrap"]

CONFIGS = ("Loc", "CRF+A", "CRF+Loc", "CRF+A+Loc")
"""The published ablation: local recogniser only; CRF with anchoring (anchors fused over frames, out-of-view ones
as context), no confidences; CRF with local confidences on the current frame only (no world model); the complete
system."""

GAINS = {"context": ("CRF+Loc", "Loc"), "anchoring": ("CRF+A+Loc", "CRF+Loc")}
"""The two gains the published ablation claims, each as (with, without): context over the local recogniser on the
current frame, and anchoring (fusion over views, out-of-view context) over the frame-only CRF."""


def table_bootstrap(right: dict[str, NDArray[np.int64]], scored: NDArray[np.int64], *, resamples: int = 2000,
                    random_state: RandomState = 0) -> dict[str, dict[str, float]]:
    """Each of :data:`GAINS` in accuracy points with a 95 % interval from a paired bootstrap over tables.

    ``right[config]`` and ``scored`` hold per table the correctly classified and the scored detections. Tables are
    resampled, not detections: the frames of one table share its objects and its arrangement, so a table's
    detections are not independent draws, and a few tables' luck moves the gains by points.
    """
    rng = check_random_state(random_state)
    n = len(scored)
    if n == 0 or scored.sum() == 0:
        return {g: {"gain": float("nan"), "low": float("nan"), "high": float("nan")} for g in GAINS}
    picks = rng.integers(0, n, (resamples, n))
    counts = scored[picks].sum(axis=1).astype(float)
    out = {}
    for gain, (with_, without) in GAINS.items():
        diff = right[with_] - right[without]
        resampled = 100 * diff[picks].sum(axis=1) / np.maximum(counts, 1)
        low, high = np.percentile(resampled, [2.5, 97.5])
        out[gain] = {"gain": float(100 * diff.sum() / scored.sum()), "low": float(low), "high": float(high)}
    return out


@dataclass
class WaiterModels:
    """Everything trained from the ontology alone for the simulation."""

    local: PointCloudRecognizer
    bank: ObservationBank
    crf_local: Any
    crf_plain: Any
    matcher: Any
    params: SegmentationParams
    seconds: dict[str, float] = field(default_factory=dict)


def train_waiter_models(domain: DomainModel, *, local_scenes: int = 60, bank_scenes: int = 20, crf_scenes: int = 1500,
                        random_state: RandomState = 0, progress: Callable[[str], None] | None = None) -> WaiterModels:
    """Train the local point recogniser on rendered frames, collect its confidences on other rendered frames (the
    bank), and train the matcher and both CRFs (with and without local confidences) on synthetic scenes."""
    rng = check_random_state(random_state)
    say = progress or (lambda _: None)
    seconds = {}
    start = time.perf_counter()
    say(f"rendering and segmenting {local_scenes * 2} frames to train the local point recogniser")
    data = rendered_objects(domain, local_scenes, views=2, random_state=rng)
    local = PointCloudRecognizer(random_state=int(rng.integers(2**31))).fit(data.graphs)
    say(f"rendering {bank_scenes * 2} more frames for the recogniser's confidence bank")
    held = rendered_objects(domain, bank_scenes, views=2, random_state=rng)
    held_confidence = local.predict_proba(held.graphs)
    bank = ObservationBank.from_rendered(domain.class_names, held_confidence, held)
    seconds["local recogniser"] = time.perf_counter() - start
    start = time.perf_counter()
    say(f"training the anchoring matcher and two CRFs on {crf_scenes} synthetic scenes and the bank's frames")
    matcher = train_matcher(domain, bank=bank, random_state=rng)
    # The bank's frames, as perception delivered them and with confidences of a recogniser that never saw them,
    # join the bank-perceived synthetic scenes. Log confidences (added to the unary) beat Eq. 6's product here.
    frames = None if held.scenes is None else replace(held.scenes, confidence=held_confidence)
    crf_local = train_crf(domain, n_scenes=crf_scenes, bank=bank, random_state=rng, confidence="log", perceived=frames)
    crf_plain = train_crf(domain, n_scenes=crf_scenes, bank=bank, confidences=False, random_state=rng, perceived=frames)
    seconds["matcher and CRFs"] = time.perf_counter() - start
    return WaiterModels(local, bank, crf_local, crf_plain, matcher, default_params(domain), seconds)


def waiter_cameras(batch: SceneBatch, scene: int, n_stops: int, rng: np.random.Generator, *,
                   fov_deg: float = 58.0) -> list[Camera]:
    """Stops around the table, each turned towards the part of the table in front of the robot (not its centre),
    so that a frame shows only part of the table."""
    centre = batch.supports.centre[scene]
    poly = batch.supports.polygon[scene]
    reach = float(np.max(np.linalg.norm(poly - centre[:2], axis=1)))
    start = rng.uniform(0, 2 * np.pi)
    cams = []
    for i in range(n_stops):
        az = start + 2 * np.pi * i / n_stops + rng.normal(0, 0.15)
        radius = reach + rng.uniform(0.1, 0.3)
        direction = np.array([np.cos(az), np.sin(az)])
        eye = (*(centre[:2] + radius * direction), centre[2] + rng.uniform(0.4, 0.55))
        look = centre[:2] + rng.uniform(0.3, 0.6) * reach * direction
        cams.append(Camera(eye, (look[0], look[1], centre[2]), fov_deg=fov_deg))
    return cams


@dataclass(frozen=True)
class SimulationReport:
    """The ablation on simulated sequences, and how well anchoring associated detections.

    ``accuracy[config][group]`` with groups "small objects", "other objects", "total"; ``counts`` the number of
    scored detections per group; anchoring figures come from the full system's world.
    """

    accuracy: dict[str, dict[str, float]]
    counts: dict[str, int]
    tables: int
    frames: int
    detections: int
    unmatched_detections: int
    association_accuracy: float
    duplicates_per_object: float
    objects_seen: int
    mean_context: float
    seconds: dict[str, float]
    per_frame_ms: float
    gains: dict[str, dict[str, float]] = field(default_factory=dict)
    """:data:`GAINS` in points on all detections, with a 95 % interval over tables (:func:`table_bootstrap`)."""
    plot_frame: dict[str, Any] | None = field(default=None, repr=False, compare=False)

    def format(self) -> str:
        groups = ("small objects", "other objects", "total")
        lines = [f"Simulated waiter robot: {self.tables} tables, {self.frames} frames, {self.detections} detections "
                 f"({self.unmatched_detections} match no true object and are not scored)",
                 f"{'':<16}" + "".join(f"{c:>12}" for c in CONFIGS) + "     n"]
        for g in groups:
            lines.append(f"{g:<16}" + "".join(f"{100 * self.accuracy[c][g]:>11.1f}%" for c in CONFIGS) + f"  {self.counts[g]:>5}")
        lines.append("published (Table I): small 46.3 / 75.0 / 72.6 / 75.5 %, other 91.2 / 90.7 / 94.4 / 93.2 %, "
                     "total 76.6 / 85.1 / 85.4 / 86.8 %")
        if self.gains:
            lines.append("gains, in points (95 % interval over tables, paired bootstrap): " + "; ".join(
                f"{g} ({w} - {wo}) {self.gains[g]['gain']:+.1f} [{self.gains[g]['low']:+.1f}, {self.gains[g]['high']:+.1f}]"
                for g, (w, wo) in GAINS.items() if g in self.gains) + "; published +8.8 and +1.4")
        lines.append(f"anchoring: {100 * self.association_accuracy:.1f} % of detections associated with the anchor of "
                     f"their true object; {self.duplicates_per_object:.2f} duplicate anchors per true object "
                     f"({self.objects_seen} objects seen); on average {self.mean_context:.1f} out-of-view anchors used as "
                     f"context per frame; world update {self.per_frame_ms:.1f} ms per frame (median)")
        lines.append("time: " + ", ".join(f"{k} {v:.1f} s" for k, v in self.seconds.items()))
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"format": "kbrec-simulation", "configs": list(CONFIGS), "accuracy": self.accuracy, "counts": self.counts,
                "tables": self.tables, "frames": self.frames, "detections": self.detections,
                "unmatched_detections": self.unmatched_detections, "association_accuracy": self.association_accuracy,
                "duplicates_per_object": self.duplicates_per_object, "objects_seen": self.objects_seen,
                "mean_context": self.mean_context, "seconds": self.seconds, "per_frame_ms": self.per_frame_ms,
                "gains": self.gains}


def _frame_detections(frame: Any, models: WaiterModels, batch: SceneBatch, scene: int,
                      rng: np.random.Generator) -> tuple[Detections, NDArray[np.int64]]:
    """Segment a rendered frame and describe it; returns the detections (with truth ids) and true labels (-1 none)."""
    seen, pose = frame.sensor_view()  # the camera's frame and pose, as the robot's sensor gives them
    try:
        seg = segment(seen, models.params, transform=pose, random_state=rng)
    except CloudError:  # e.g. too little of the table top in view: the frame detects nothing
        k = len(batch.class_names)
        return Detections(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, k)), truth=[]), np.zeros(0, np.int64)
    quality = match_truth(seg, frame.visible_points)
    lo = int(batch.node_ptr[scene])
    conf = None
    if seg.n_segments:
        desc = describe_segments(seg, voxel_size=models.params.voxel_size, viewpoint=frame.camera.position)
        conf = models.local.predict_proba(descriptor_graphs(desc, class_names=batch.class_names))
    obj = quality.segment_object
    truth = [str(batch.object_ids[lo + o]) if o >= 0 else "" for o in obj]
    labels = np.where(obj >= 0, batch.labels[lo + np.maximum(obj, 0)], -1)
    scene = seg.scene
    if conf is not None:
        from dataclasses import replace

        scene = replace(scene, confidence=conf)
    return Detections.from_scene(scene, truth=truth), labels.astype(np.int64)


def _recognise_frame(model: Any, extractor: Any, det: Detections, names: tuple[str, ...]) -> NDArray[np.int64]:
    """The CRF over one frame's detections with their current confidences, no anchors (the published CRF+Loc)."""
    if not len(det):
        return np.zeros(0, np.int64)
    support = Supports.none(1) if det.support_polygon is None else Supports(
        np.array([det.support_centre]), np.array([det.support_polygon]))
    scene = SceneBatch.one_scene(scene_id="frame", primitives=det.primitives(), object_ids=[f"d{i}" for i in range(len(det))],
                                 measured=dict(det.measured), confidence=det.confidence, supports=support, class_names=names)
    return model.predict(extractor.transform(scene))


def simulate_waiter(domain: DomainModel, models: WaiterModels, *, tables: int = 12, stops: int = 8,
                    random_state: RandomState = 1, plot_at: tuple[int, int] | None = (0, 4),
                    progress: Callable[[int], None] | None = None) -> SimulationReport:
    """Run the waiter robot around ``tables`` held-out synthetic tables with ``stops`` frames each and score the
    four configurations of :data:`CONFIGS` on every detection that matches a true object."""
    rng = check_random_state(random_state)
    batch = SceneGenerator(domain, random_state=rng).sample(tables)
    names = domain.class_names
    small = np.isin(names, domain.small_class_names)  # kbrec:smallObject in the ontology (the cutlery)
    right = {c: defaultdict(int) for c in CONFIGS}
    counts: dict[str, int] = defaultdict(int)
    table_right = {c: np.zeros(tables, np.int64) for c in CONFIGS}  # per table, for the gains' intervals
    table_scored = np.zeros(tables, np.int64)
    assoc: list[tuple[str, str]] = []
    n_frames = n_det = unmatched = 0
    context_sizes, update_ms = [], []
    plot_frame = None
    perception_s = world_s = 0.0
    frame_features = extractor_for(models.crf_local, domain)
    for s in range(tables):
        worlds = {
            "CRF+A": World(domain, models.crf_plain, matcher=models.matcher, params=WorldParams(use_confidence=False)),
            "CRF+A+Loc": World(domain, models.crf_local, matcher=models.matcher),
        }
        for f, camera in enumerate(waiter_cameras(batch, s, stops, rng)):
            start = time.perf_counter()
            frame = render_scene(batch, domain, camera, scene=s, random_state=rng)
            det, labels = _frame_detections(frame, models, batch, s, rng)
            perception_s += time.perf_counter() - start
            start = time.perf_counter()
            results: dict[str, FrameResult] = {c: w.observe(det, camera, timestamp=2.0 * f) for c, w in worlds.items()}
            world_s += time.perf_counter() - start
            frame_only = _recognise_frame(models.crf_local, frame_features, det, names)
            update_ms.append(1000 * results["CRF+A+Loc"].seconds)
            n_frames += 1
            n_det += len(det)
            scored = labels >= 0
            unmatched += int((~scored).sum())
            for i in np.flatnonzero(scored):
                group = "small objects" if small[labels[i]] else "other objects"
                counts[group] += 1
                counts["total"] += 1
                table_scored[s] += 1
                predictions = {"Loc": int(np.argmax(det.confidence[i])) if det.confidence is not None else -1,
                               "CRF+Loc": int(frame_only[i])}
                for c, r in results.items():
                    predictions[c] = names.index(r.objects[i].class_name)
                for c, p in predictions.items():
                    hit = int(p == labels[i])
                    right[c][group] += hit
                    right[c]["total"] += hit
                    table_right[c][s] += hit
            full = results["CRF+A+Loc"]
            context_sizes.append(len(full.context))
            assoc.extend((f"{s}:{o.anchor_id}", f"{s}:{det.truth[o.detection]}") for o in full.objects if det.truth[o.detection])
            if plot_at == (s, f):
                world = worlds["CRF+A+Loc"]
                plot_frame = {"anchors": world.anchors(), "result": full, "camera": camera, "support": world.support,
                              "truth": {o.anchor_id: names[labels[o.detection]] if labels[o.detection] >= 0 else None
                                        for o in full.objects}}
            if progress is not None:
                progress(1)
    accuracy = {c: {g: right[c][g] / counts[g] if counts[g] else float("nan")
                    for g in ("small objects", "other objects", "total")} for c in CONFIGS}
    # Anchoring: each anchor stands for the true object most of its detections came from.
    by_anchor: dict[str, Counter] = defaultdict(Counter)
    for anchor, obj in assoc:
        by_anchor[anchor][obj] += 1
    owner = {a: c.most_common(1)[0][0] for a, c in by_anchor.items()}
    correct = sum(owner[a] == o for a, o in assoc)
    anchors_of: dict[str, set[str]] = defaultdict(set)
    for a, o in owner.items():
        anchors_of[o].add(a)
    seen = {o for _, o in assoc}
    duplicates = float(np.mean([max(len(anchors_of.get(o, ())) - 1, 0) for o in seen])) if seen else 0.0
    return SimulationReport(
        accuracy, dict(counts), tables, n_frames, n_det, unmatched, correct / len(assoc) if assoc else float("nan"),
        duplicates, len(seen), float(np.mean(context_sizes)) if context_sizes else 0.0,
        {**models.seconds, "perception of the sequences": perception_s, "world models": world_s},
        float(np.median(update_ms)) if update_ms else 0.0,
        gains=table_bootstrap(table_right, table_scored, random_state=rng), plot_frame=plot_frame)
