"""From sensor data to recognised objects: segmentation -> (local point recogniser) -> features -> recogniser.

This sits on top of perception, features and recognisers; the command line's ``kbrec recognize`` and the demo call
it. Results are scene-file scenes whose objects carry the predicted label and the class probabilities.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kbrec._errors import KbrecError
from kbrec.domain import DomainModel, local_name
from kbrec.evaluation import extractor_for, screen_measured
from kbrec.perception import (
    Cloud,
    PointCloudRecognizer,
    Segmentation,
    SegmentationParams,
    default_params,
    describe_segments,
    descriptor_graphs,
    segment,
)
from kbrec.recognizers import Recognizer
from kbrec.scenes import SceneBatch, make_header, scene_dicts, write_scene_dicts

__all__ = ["Recognition", "recognize_scenes", "recognize_cloud", "write_recognition",
           "recognition_anchors"]


@dataclass(frozen=True)
class Recognition:
    """Recognised objects of one or more scenes.

    Attributes
    ----------
    scene : SceneBatch
        The scenes with ``labels`` set to the predicted classes and ``confidence`` to the local recogniser's
        confidences (None without one).
    probabilities : ndarray of shape (n_objects, n_classes)
        The recogniser's class probabilities (marginals for the CRF).
    segmentation : Segmentation or None
        How the cloud was segmented (None when the input was a scene file).
    notes : tuple of str
        What recognition had to say: measured features set aside (``kbrec.evaluation.screen_measured``), belief
        propagation that did not converge.
    atypicality : ndarray of shape (n_objects, n_classes) or None
        How far each object is from each class, in the class's own scale (``CRFRecognizer.class_atypicality``;
        None for a recogniser without it). An object above 1 for every class is ``unknown`` (label -1).
    """

    scene: SceneBatch
    probabilities: NDArray[np.float64]
    segmentation: Segmentation | None = None
    notes: tuple[str, ...] = ()
    atypicality: NDArray[np.float64] | None = None

    @property
    def unknown(self) -> NDArray[np.bool_]:
        """Objects that fit no class (rejected, label -1)."""
        return self.scene.labels < 0

    def closest(self, i: int, n: int = 3) -> list[tuple[str, float]]:
        """The ``n`` classes object ``i`` is least atypical for, with its atypicality (empty without one)."""
        if self.atypicality is None or not np.isfinite(self.atypicality[i]).any():
            return []
        order = np.argsort(self.atypicality[i])[:n]
        return [(self.class_names[k], float(self.atypicality[i, k])) for k in order]

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.scene.class_names

    def scene_dicts(self) -> Iterator[dict[str, Any]]:
        """Scene-file dictionaries whose objects also carry ``probabilities`` (class name -> probability)."""
        offset = 0
        for scene in scene_dicts(self.scene):
            for obj in scene["objects"]:
                obj["probabilities"] = {c: round(float(p), 6) for c, p in zip(self.class_names, self.probabilities[offset])}
                if self.scene.labels[offset] < 0:
                    obj["unknown"] = {"closest": [{"class": c, "atypicality": round(a, 3)} for c, a in self.closest(offset)]}
                if self.segmentation is not None:
                    self.segmentation.annotate(offset, obj)
                offset += 1
            yield scene


def _check_classes(model: Any, domain: DomainModel, what: str) -> None:
    if tuple(model.classes_) != domain.class_names:
        raise KbrecError(f"the {what} knows the classes {list(model.classes_)}, but the domain {domain.name} has "
                         f"{list(domain.class_names)}; train it on this domain's ontology")


def recognize_scenes(batch: SceneBatch, domain: DomainModel, model: Recognizer, *, screen: bool = True,
                     reject: bool = True) -> Recognition:
    """Run a recogniser on scenes whose objects have geometry (and optionally confidences, measured features).

    With ``screen``, a model trained on the ontology's synthetic scenes first tests the scenes' measured features
    against the ontology and recognises without those the sensor defines differently (said in ``notes``). With
    ``reject``, an object farther from every class than nearly all of that class's training objects (atypicality
    above 1, see ``CRFRecognizer.class_atypicality``) is ``unknown``: label -1, its closest classes kept in
    ``atypicality``, rather than a confident wrong class; so is an object flagged ``undersized`` (a segment smaller
    than the domain's smallest object, as ``kbrec segment`` writes it) or ``off_support`` (found in a frame where the
    domain's support is not in view)."""
    if isinstance(model, PointCloudRecognizer):
        raise KbrecError("a point recogniser needs point clouds (recognize_cloud); scenes without points need a CRF "
                         "or local model trained on the ontology's features")
    _check_classes(model, domain, "model")
    extractor = extractor_for(model, domain)
    notes: list[str] = []
    if screen and getattr(model, "training_source_", None) == "synthetic" and batch.n_nodes:
        screens, batch_for_model = screen_measured(model, extractor, batch)
        notes += [s.note() for s in screens if s.set_aside]
    else:
        batch_for_model = batch
    k = len(domain.class_names)
    if not batch.n_nodes:
        return Recognition(batch, np.zeros((0, k)), notes=tuple(notes))
    graphs = extractor.transform(batch_for_model)
    atypicality = None
    if hasattr(model, "infer"):
        result = model.infer(graphs)  # the per-class atypicality comes with it: it softens the marginals
        proba, labels, atypicality = result.probabilities, result.labels, result.class_atypicality
        if result.unconverged_scenes:
            notes.append(f"belief propagation did not converge on {result.unconverged_scenes} of the "
                         f"{result.scenes_with_edges} scenes with context edges (their marginals are approximate)")
    else:
        proba = model.predict_proba(graphs)
        labels = np.argmax(proba, axis=1).astype(np.int64)
        if hasattr(model, "class_atypicality"):
            atypicality = model.class_atypicality(graphs)
    if atypicality is not None and not np.isfinite(atypicality).any():
        atypicality = None  # a model without class features cannot tell
    if reject and atypicality is not None:
        unknown = atypicality.min(axis=1) > 1.0
        labels = np.where(unknown, -1, labels)
        if unknown.any():
            notes.append(f"{int(unknown.sum())} of {len(labels)} objects fit no class (unknown): each is farther from "
                         "every class's typical values than nearly all of that class's training objects")
    support = domain.support_class.name if domain.support_class is not None else "support"
    for flags, why in ((batch.undersized, "smaller than the domain's smallest object, which no class of the domain can be"),
                       (batch.off_support, f"where no {support} is in view, and the domain's objects stand on one")):
        flagged = flags & (labels >= 0) if reject and flags is not None else np.zeros(0, bool)
        if flagged.any():  # what segmentation found no class of the domain can be
            labels = np.where(flagged, -1, labels)
            notes.append(f"{int(flagged.sum())} more objects are unknown: segmentation found them {why}")
    return Recognition(replace(batch, labels=labels), proba, notes=tuple(notes), atypicality=atypicality)


def recognize_cloud(cloud: Cloud, domain: DomainModel, model: Recognizer, *, local: PointCloudRecognizer | None = None,
                    params: SegmentationParams | None = None, transform: NDArray[np.float64] | None = None,
                    viewpoint: tuple[float, float, float] | None = None, scene_id: str = "scene-0",
                    random_state: int | None = 0, reject: bool = True) -> Recognition:
    """Segment ``cloud`` and recognise its segments.

    Parameters
    ----------
    cloud : Cloud
    domain : DomainModel
    model : Recognizer
        A CRF (or local) model on the ontology's features, or a :class:`PointCloudRecognizer` for local-only results.
    local : PointCloudRecognizer, optional
        Gives each segment a confidence vector first (what a CRF trained with confidences needs).
    params : SegmentationParams, optional
        Defaults to :func:`kbrec.perception.default_params` for the domain.
    transform : ndarray of shape (4, 4), optional
        Sensor-to-world transform (else the floor is found).
    viewpoint : tuple of 3 floats, optional
        Sensor position in the world frame, to orient normals for the point descriptors.
    reject : bool, default=True
        Objects that fit no class are ``unknown`` (see :func:`recognize_scenes`); so are the segments smaller than
        the domain's smallest object that the sensor still resolves (``Segmentation.undersized``, carried in the
        scene as ``SceneBatch.undersized``) and those of a tabletop frame with no table top in view
        (``Segmentation.off_support``), which without ``reject`` get their best class like the others.
    """
    params = default_params(domain) if params is None else params
    seg = segment(cloud, params, transform=transform, measured=domain.measured_quantities, scene_id=scene_id,
                  class_names=domain.class_names, random_state=random_state, keep_small=True)
    scene = seg.scene
    points_model = model if isinstance(model, PointCloudRecognizer) else local
    confidence = None
    if points_model is not None:
        _check_classes(points_model, domain, "point recogniser")
        if scene.n_nodes:
            desc = describe_segments(seg, voxel_size=params.voxel_size, viewpoint=viewpoint)
            confidence = points_model.predict_proba(descriptor_graphs(desc, class_names=domain.class_names))
        else:
            confidence = np.zeros((0, len(domain.class_names)))
        scene = replace(scene, confidence=confidence)
    if isinstance(model, PointCloudRecognizer):
        labelled = replace(scene, labels=np.argmax(confidence, axis=1).astype(np.int64) if len(confidence) else scene.labels)
        return Recognition(labelled, confidence, seg)
    result = recognize_scenes(scene, domain, model, screen=False, reject=reject)  # kbrec measures the cloud its own way
    return replace(result, segmentation=seg, notes=seg.notes + result.notes)


def write_recognition(path: str | Path, recognition: Recognition, domain: DomainModel, **header: object) -> Path:
    """Write recognised scenes as a scene file (labels = predictions, plus ``probabilities`` per object)."""
    path = Path(path)
    head = make_header(domain.ontology_iri or domain.name, domain.class_names, source="kbrec recognize", **header)
    write_scene_dicts(path, recognition.scene_dicts(), head)
    return path


def recognition_anchors(recognition: Recognition, *, timestamp: float = 0.0) -> list[Any]:
    """The recognised objects as anchors seen once (for write-back without a world model).

    An object's anchor id is its object id, scoped by its scene's id (``<scene>.<object>``) when the recognition
    holds several scenes, since object ids need only be unique within a scene; characters an IRI cannot carry
    become ``_``."""
    from kbrec.anchoring import Anchor

    b = recognition.scene
    names = b.class_names
    scene_of = np.repeat(np.arange(b.n_scenes), np.diff(b.node_ptr))
    ids = [str(o) if b.n_scenes == 1 else f"{b.scene_ids[scene_of[i]]}.{o}" for i, o in enumerate(b.object_ids)]
    ids = [re.sub(r"[^A-Za-z0-9._-]", "_", i) for i in ids]
    out = []
    for i in range(b.n_nodes):
        dist = {c: float(p) for c, p in zip(names, recognition.probabilities[i])}
        label = int(np.argmax(recognition.probabilities[i]))
        axes = b.primitives.axes[i]
        atypical = None if recognition.atypicality is None else \
            {c: float(a) for c, a in zip(names, recognition.atypicality[i]) if np.isfinite(a)}
        out.append(Anchor(id=ids[i], class_name=names[label], probability=dist[names[label]], distribution=dist,
                          centroid=tuple(map(float, b.primitives.centroid[i])),
                          extents=tuple(map(float, b.primitives.extents[i])), axes=tuple(tuple(map(float, r)) for r in axes),
                          track=str(b.track_ids[i]), first_seen=timestamp, last_seen=timestamp,
                          unknown=bool(b.labels[i] < 0), atypicality=atypical))
    return out
