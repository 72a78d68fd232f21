"""``vision_msgs/Detection3DArray`` both ways: a detector's boxes with class hypotheses in as kbrec detections (the
hypotheses are the local confidences), the world model's anchors out (one Detection3D per anchor, its class
distribution as the hypotheses, most probable first, the anchor's box as the bounding box and its id as the id)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from kbrec.anchoring import Anchor, Detections
from kbrec.domain import DomainModel
from kbrec.ros._errors import MessageError
from kbrec.ros._typestore import make_header, typestore

__all__ = ["anchors_to_detections", "detections_from_msg", "box_pose", "box_poses"]

Array = NDArray[np.float64]


def box_poses(centroids: Array, axes: Array | None = None) -> list[Any]:
    """``geometry_msgs/Pose`` messages at ``centroids`` (n, 3), each turned as its box axes (columns, (n, 3, 3))
    are (a left-handed set has its third axis flipped), or unturned without ``axes``. One rotation conversion for
    all (a frame's anchors)."""
    t = typestore().types
    centroids = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
    if not len(centroids):
        return []
    if axes is None:
        quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(centroids), 1))
    else:
        r = np.array(axes, dtype=np.float64).reshape(-1, 3, 3)
        r[np.linalg.det(r) < 0, :, 2] *= -1
        quats = Rotation.from_matrix(r).as_quat()
    point, quaternion, pose = t["geometry_msgs/msg/Point"], t["geometry_msgs/msg/Quaternion"], t["geometry_msgs/msg/Pose"]
    return [pose(position=point(x=float(c[0]), y=float(c[1]), z=float(c[2])),
                 orientation=quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
            for c, q in zip(centroids, quats)]


def box_pose(centroid: Sequence[float], axes: Array) -> Any:
    """A ``geometry_msgs/Pose`` at ``centroid`` turned as the box axes (columns) are."""
    return box_poses(np.asarray(centroid)[None], np.asarray(axes)[None])[0]


def anchors_to_detections(anchors: Sequence[Anchor], *, frame_id: str, stamp: int) -> Any:
    """The anchors as a ``vision_msgs/Detection3DArray`` in ``frame_id`` (the world frame) at ``stamp`` ns.

    Each anchor gives one Detection3D: ``id`` is the anchor's id (stable while the world keeps it), ``results``
    its class distribution as hypotheses sorted by score (each with the box's pose), ``bbox`` its box.
    """
    t = typestore().types
    with_pose, hypothesis = t["vision_msgs/msg/ObjectHypothesisWithPose"], t["vision_msgs/msg/ObjectHypothesis"]
    header = make_header(frame_id, stamp)
    out = []
    poses = box_poses(np.array([a.centroid for a in anchors]), np.array([a.axes for a in anchors]))
    for a, pose in zip(anchors, poses):
        covariance = t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36))  # shared: one box
        ranked = sorted(a.distribution.items(), key=lambda kv: -kv[1])
        results = [with_pose(hypothesis=hypothesis(class_id=name, score=float(p)), pose=covariance) for name, p in ranked]
        size = t["geometry_msgs/msg/Vector3"](x=float(a.extents[0]), y=float(a.extents[1]), z=float(a.extents[2]))
        out.append(t["vision_msgs/msg/Detection3D"](header=header, results=results,
                                                     bbox=t["vision_msgs/msg/BoundingBox3D"](center=pose, size=size),
                                                     id=a.id))
    return t["vision_msgs/msg/Detection3DArray"](header=header, detections=out)


def _class_index(domain: DomainModel) -> dict[str, int]:
    """Class id -> index in the domain's classes: local names, labels and IRIs, and the names in lower case."""
    index: dict[str, int] = {}
    names = domain.class_names
    for c in domain.classes:
        if c.name in names:
            j = names.index(c.name)
            for key in (c.name, c.label, c.iri, c.name.lower(), (c.label or "").lower()):
                if key:
                    index.setdefault(key, j)
    return index


def detections_from_msg(msg: Any, domain: DomainModel, *, transform: Array | None = None) -> tuple[Detections, list[str]]:
    """A ``vision_msgs/Detection3DArray`` as kbrec detections, with what was made of it.

    Parameters
    ----------
    msg : Detection3DArray
    domain : DomainModel
        Hypotheses name its classes by local name, label or IRI (``Mug``, ``mug``,
        ``https://w3id.org/kbrec/ontologies/tabletop#Mug``); others are passed over and said so.
    transform : ndarray of shape (4, 4), optional
        The message frame's pose in the world frame (from tf); by default the boxes are taken to be in a z-up world
        frame already.

    Returns
    -------
    detections : Detections
        Box centres, axes (the orientation's rotation; a zero quaternion is taken as no rotation), sizes, a
        confidence row per detection from its hypotheses (NaN when none names a domain class: unknown), and the
        detection ids as track ids.
    notes : list of str

    Raises
    ------
    MessageError
        The message is not in the vision_msgs 4.x layout.
    """
    try:
        return _detections(msg, domain, transform)
    except AttributeError as exc:  # a bag's own, older vision_msgs (e.g. 2.x: hypotheses without ObjectHypothesis)
        raise MessageError(f"Detection3DArray is not in the layout of vision_msgs 4.x (ROS 2 Humble on), which kbrec "
                           f"reads: {exc}") from None


def _detections(msg: Any, domain: DomainModel, transform: Array | None) -> tuple[Detections, list[str]]:
    index, k = _class_index(domain), len(domain.class_names)
    n = len(msg.detections)
    centroid, extents = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    axes = np.tile(np.eye(3), (n, 1, 1))
    confidence = np.full((n, k), np.nan)
    tracks = np.array([str(d.id) for d in msg.detections], dtype=str) if n else np.zeros(0, dtype=str)
    unknown: Counter[str] = Counter()
    unrotated = 0
    for i, d in enumerate(msg.detections):
        p, o, s = d.bbox.center.position, d.bbox.center.orientation, d.bbox.size
        centroid[i], extents[i] = (p.x, p.y, p.z), (s.x, s.y, s.z)
        q = np.array([o.x, o.y, o.z, o.w], dtype=np.float64)
        if not np.isfinite(q).all():
            axes[i] = np.nan  # dropped, and said so, when the detections are checked
        elif np.linalg.norm(q) < 1e-9:
            unrotated += 1
        else:
            axes[i] = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
        for r in d.results:  # a class named twice keeps its higher score; classes not named get 0
            name = str(r.hypothesis.class_id)
            j = index.get(name, index.get(name.lower()))
            if j is None:
                unknown[name] += 1
            else:
                confidence[i, j] = np.fmax(confidence[i, j], float(r.hypothesis.score))
        if not np.isnan(confidence[i]).all():
            confidence[i] = np.nan_to_num(confidence[i], nan=0.0)
    if transform is not None and n:
        rot, shift = transform[:3, :3], transform[:3, 3]
        centroid = centroid @ rot.T + shift
        axes = np.einsum("ij,njk->nik", rot, axes)
    notes = []
    if unknown:
        listed = ", ".join(f"{c!r}" + (f" (x{m})" if m > 1 else "") for c, m in unknown.most_common(10))
        notes.append(f"hypotheses of classes not in domain {domain.name} passed over: {listed}")
    if unrotated:
        notes.append(f"{unrotated} detection(s) with a zero quaternion taken as unrotated boxes")
    return Detections(centroid, axes, extents, confidence, tracks), notes
