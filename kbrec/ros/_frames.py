"""One frame of a bag as the world model's input: detections in the world frame and the camera they were seen from.

A cloud is segmented (in the world frame its transform gives, or levelled on the floor or support), each segment
described by the local point recogniser when there is one, and the camera is the sensor's pose with a field of
view that covers the frame's points. A detector's Detection3DArray comes with no viewpoint: its camera sees
nothing, so anchors are never counted as missed from it, only retired when unseen for long.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kbrec.anchoring import Detections
from kbrec.domain import DomainModel
from kbrec.geometry import Camera
from kbrec.perception import Cloud, CloudError, SegmentationParams, describe_segments, descriptor_graphs, segment
from kbrec.ros._pointcloud import CloudArrays
from kbrec.ros._vision import detections_from_msg

__all__ = ["Perceived", "perceive_cloud", "perceive_detections", "sensor_camera", "blind_camera"]

Array = NDArray[np.float64]
_DEFAULT_IMAGE = (480, 640)
_CAMERA_SAMPLE = 20_000


@dataclass(frozen=True, kw_only=True)
class Perceived:
    """What one frame gave the world model.

    Attributes
    ----------
    detections : Detections
        In the world frame.
    camera : Camera
    notes : tuple of str
        What perception had to say (a frame it could not segment, points it dropped, classes it did not know).
    seconds : dict of str to float
        Wall time per stage ("segmentation", "local recognition").
    support_plane : ndarray of shape (4,) or None
        The table top's plane a tabletop cloud was segmented on, in the world frame: the next frame's
        ``previous_support`` (see :func:`kbrec.perception.segment`).
    """

    detections: Detections
    camera: Camera
    notes: tuple[str, ...] = ()
    seconds: dict[str, float] = field(default_factory=dict)
    support_plane: Array | None = None


def blind_camera() -> Camera:
    """A camera that sees nothing (zero range): for detections whose viewpoint is unknown."""
    return Camera((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), max_range=1e-9)


def sensor_camera(transform: Array, points: Array, shape: tuple[int, int]) -> Camera:
    """The camera a frame was seen from: at the sensor frame's origin (``transform`` maps sensor to world), looking
    along the mean direction of its returns, with the field of view and range that just cover them.

    This needs no convention for the sensor frame's axes (an optical frame looks along z, a ``camera_link`` along
    x). ``shape`` is the organised cloud's (height, width), which sets the image's aspect ratio. A regular sample
    of 20,000 returns sets the view.
    """
    rot, pos = transform[:3, :3], transform[:3, 3]
    stride = max(1, len(points) // _CAMERA_SAMPLE)  # neighbouring returns add nothing to the view's extent
    rel = points[::stride] @ np.ascontiguousarray(rot.T)  # (a transposed view: BLAS's slow path)
    dist = np.linalg.norm(rel, axis=1)
    ok = dist > 1e-6
    if not ok.any():
        return blind_camera()
    forward = (rel[ok] / dist[ok, None]).mean(axis=0)
    if np.linalg.norm(forward) < 1e-6:
        forward = rot[:, 2]
    forward = forward / np.linalg.norm(forward)
    if np.linalg.norm(forward[:2]) < 1e-3:  # Camera keeps z up: it cannot look straight down; tilt it a little
        forward = forward + np.array([1e-3, 0.0, 0.0])
    h, w = shape if shape[0] > 1 else _DEFAULT_IMAGE
    reach = float(dist.max())
    cam = Camera(tuple(pos), tuple(pos + forward), width=w, height=h, max_range=reach)
    c = rel[ok] @ cam.rotation  # camera coordinates (the camera is at pos)
    front = c[:, 2] > 1e-6
    if not front.any():
        return cam
    tan_h = float(np.max(np.abs(c[front, 0] / c[front, 2])))
    tan_v = float(np.max(np.abs(c[front, 1] / c[front, 2])))
    focal = min(0.5 * w / max(tan_h, 1e-6), 0.5 * h / max(tan_v, 1e-6))
    fov = float(np.clip(2.0 * np.degrees(np.arctan(0.5 * w / focal)), 1.0, 170.0))
    return Camera(tuple(pos), tuple(pos + forward), fov_deg=fov, width=w, height=h, max_range=reach)


def _no_detections(k: int) -> Detections:
    return Detections(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, k)))


def perceive_cloud(cloud: CloudArrays, domain: DomainModel, params: SegmentationParams, *,
                   transform: Array | None = None, local: Any = None, source: str = "<cloud>",
                   previous_support: Array | None = None) -> Perceived:
    """Segment one cloud frame into detections (with the local recogniser's confidences when ``local`` is given).

    ``transform`` is the sensor-to-world transform (from tf); without it the cloud is levelled as ``params`` say
    (``params.up``: the sensor's rough up direction). ``previous_support`` is the previous frame's
    ``Perceived.support_plane``: the table top is kept from it when it still fits. A frame that cannot be segmented
    (no floor or table found, too few points) gives no detections and says why in the notes.
    """
    k = len(domain.class_names)
    start = time.perf_counter()
    if cloud.organised:  # the pixel grid, holes and all: segmentation clusters along it
        given = Cloud(cloud.points, cloud.colors, None, source, cloud.shape)
    else:
        valid = cloud.valid
        given = Cloud(cloud.points[valid], None if cloud.colors is None else cloud.colors[valid], None, source)
    points = cloud.points[:: max(1, len(cloud.points) // _CAMERA_SAMPLE)]  # a regular sample sets the camera's view
    points = points[np.isfinite(points[:, 0])]
    try:
        seg = segment(given, params, transform=transform, measured=domain.measured_quantities, scene_id=source,
                      class_names=domain.class_names, previous_support=previous_support)
    except CloudError as exc:
        camera = blind_camera() if transform is None else sensor_camera(transform, points, cloud.shape)
        return Perceived(detections=_no_detections(k), camera=camera, notes=(f"no detections: {exc}",),
                         seconds={"segmentation": time.perf_counter() - start})
    seconds = {"segmentation": time.perf_counter() - start}
    camera = sensor_camera(seg.transform, points, cloud.shape)
    scene = seg.scene
    if local is not None:
        start = time.perf_counter()
        if seg.n_segments:
            desc = describe_segments(seg, voxel_size=params.voxel_size, viewpoint=camera.position)
            confidence = local.predict_proba(descriptor_graphs(desc, class_names=domain.class_names))
        else:
            confidence = np.zeros((0, k))
        scene = replace(scene, confidence=confidence)
        seconds["local recognition"] = time.perf_counter() - start
    return Perceived(detections=Detections.from_scene(scene), camera=camera, notes=tuple(seg.notes), seconds=seconds,
                     support_plane=seg.support_plane)


def perceive_detections(msg: Any, domain: DomainModel, *, transform: Array | None = None) -> Perceived:
    """A detector's Detection3DArray as the world model's input (see :func:`detections_from_msg`)."""
    detections, notes = detections_from_msg(msg, domain, transform=transform)
    return Perceived(detections=detections, camera=blind_camera(), notes=tuple(notes))
