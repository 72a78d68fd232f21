"""The world model's anchors as a ``visualization_msgs/MarkerArray`` for RViz: a translucent CUBE per anchor in its
class's colour and a TEXT_VIEW_FACING label above it ("Mug 0.93"). An anchor keeps its marker id (the number of its
anchor id) for as long as the world keeps it, so RViz moves the marker instead of adding one; a retired anchor's
markers are DELETEd."""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from kbrec.anchoring import Anchor
from kbrec.ros._typestore import make_header, typestore
from kbrec.ros._vision import box_poses

__all__ = ["anchor_markers", "marker_id", "BOX_NAMESPACE", "LABEL_NAMESPACE"]

BOX_NAMESPACE, LABEL_NAMESPACE = "kbrec/boxes", "kbrec/labels"

# matplotlib's tab10, which tells up to ten classes apart
_PALETTE = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75],
                     [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]]) / 255.0


def marker_id(anchor_id: str) -> int:
    """The marker id of an anchor: the number of ``anchor-000012`` (12), else a stable 31-bit hash of the id."""
    tail = anchor_id.rsplit("-", 1)[-1]
    return int(tail) % 2**31 if tail.isdigit() else zlib.crc32(anchor_id.encode("utf-8")) & 0x7FFFFFFF


def _marker(header: Any, ns: str, ident: int, action: int, *, kind: int = 0, pose: Any = None,
            scale: tuple[float, float, float] = (0.0, 0.0, 0.0), color: tuple[float, float, float, float] = (0, 0, 0, 0),
            text: str = "") -> Any:
    t = typestore().types
    m = t["visualization_msgs/msg/Marker"]
    return m(header=header, ns=ns, id=ident, type=kind, action=action,
             pose=pose if pose is not None else t["geometry_msgs/msg/Pose"](
                 position=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                 orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
             scale=t["geometry_msgs/msg/Vector3"](x=float(scale[0]), y=float(scale[1]), z=float(scale[2])),
             color=t["std_msgs/msg/ColorRGBA"](r=float(color[0]), g=float(color[1]), b=float(color[2]), a=float(color[3])),
             lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False, points=[], colors=[],
             texture_resource="", texture=t["sensor_msgs/msg/CompressedImage"](
                 header=header, format="", data=np.zeros(0, dtype=np.uint8)),
             uv_coordinates=[], text=text, mesh_resource="",
             mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
             mesh_use_embedded_materials=False)


def anchor_markers(anchors: Sequence[Anchor], retired: Sequence[str] = (), *, class_names: Sequence[str],
                   frame_id: str, stamp: int) -> Any:
    """A MarkerArray that shows ``anchors`` and removes the markers of the ``retired`` anchor ids.

    Parameters
    ----------
    anchors : sequence of Anchor
    retired : sequence of str, default=()
        Ids of anchors the world no longer holds.
    class_names : sequence of str
        The domain's classes, which fix each class's colour.
    frame_id : str
        The world frame (RViz's fixed frame).
    stamp : int
        Nanoseconds.
    """
    t = typestore().types
    m = t["visualization_msgs/msg/Marker"]
    header = make_header(frame_id, stamp)
    colour = {c: _PALETTE[i % len(_PALETTE)] for i, c in enumerate(class_names)}
    out = []
    extents = [np.maximum(np.asarray(a.extents, dtype=np.float64), 1e-3) for a in anchors]  # RViz draws no zero scale
    heights = [float(np.clip(0.25 * e.max(), 0.03, 0.2)) for e in extents]
    tops = [np.asarray(a.centroid, dtype=np.float64) + [0.0, 0.0, 0.5 * float(np.abs(np.asarray(a.axes)[2]) @ e) + 0.6 * h]
            for a, e, h in zip(anchors, extents, heights)]
    boxes = box_poses(np.array([a.centroid for a in anchors]), np.array([a.axes for a in anchors]))
    for a, pose, label, ext, height in zip(anchors, boxes, box_poses(np.array(tops)), extents, heights):
        ident = marker_id(a.id)
        r, g, b = _PALETTE[7] if a.unknown else colour.get(a.class_name, _PALETTE[7])
        out.append(_marker(header, BOX_NAMESPACE, ident, m.ADD, kind=m.CUBE, pose=pose, scale=tuple(ext),
                           color=(r, g, b, 0.5)))
        out.append(_marker(header, LABEL_NAMESPACE, ident, m.ADD, kind=m.TEXT_VIEW_FACING, pose=label,
                           scale=(0.0, 0.0, height), color=(1.0, 1.0, 1.0, 1.0), text=_label(a)))
    for anchor_id in retired:
        ident = marker_id(anchor_id)
        out.extend(_marker(header, ns, ident, m.DELETE) for ns in (BOX_NAMESPACE, LABEL_NAMESPACE))
    return t["visualization_msgs/msg/MarkerArray"](markers=out)


def _label(anchor: Anchor) -> str:
    """The text over an anchor's box: its class and probability, or ``unknown`` and the class it is nearest."""
    if anchor.unknown:
        return f"unknown (nearest {anchor.class_name})"
    return f"{anchor.class_name} {anchor.probability:.2f}"
