"""The ROS 2 message types kbrec reads and writes, and their headers, without a ROS installation: rosbags' Humble typestore, with
``vision_msgs`` (which rosbags does not ship) registered from its message definitions.

A bag that carries its own definitions of types the Humble store lacks is read with those (a detector's bag from
another distribution may define ``vision_msgs`` differently); kbrec's own ``vision_msgs`` fill in the rest.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from typing import Any

from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

__all__ = ["POINTCLOUD2", "TF_MESSAGE", "DETECTION3D_ARRAY", "MARKER_ARRAY", "VISION_MSGS", "typestore",
           "bag_typestore", "make_header", "header_ns"]

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
DETECTION3D_ARRAY = "vision_msgs/msg/Detection3DArray"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"

VISION_MSGS: dict[str, str] = {
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": "vision_msgs/ObjectHypothesis hypothesis\n"
                                                "geometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection3D": "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
                                   "vision_msgs/BoundingBox3D bbox\nstring id\n",
    "vision_msgs/msg/Detection3DArray": "std_msgs/Header header\nvision_msgs/Detection3D[] detections\n",
}
"""The ROS 2 Humble ``vision_msgs`` 4.x definitions of the 3-D detection messages (their .msg files)."""


def _vision_types() -> dict[str, Any]:
    types: dict[str, Any] = {}
    for name, text in VISION_MSGS.items():
        types.update(get_types_from_msg(text, name))
    return types


def _humble_with(types: dict[str, Any]) -> Any:
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register({name: t for name, t in types.items() if name not in store.fielddefs})
    return store


@functools.cache
def typestore() -> Any:
    """The Humble typestore with kbrec's ``vision_msgs``: what kbrec writes with (shared; do not register into it)."""
    return _humble_with(_vision_types())


def bag_typestore(connections: Iterable[Any]) -> Any:
    """A typestore for reading a bag: Humble, then the types the bag's connections define that Humble lacks, then
    kbrec's ``vision_msgs`` for any still missing. A definition rosbags cannot parse is passed over (the message
    then decodes with kbrec's own definition, or fails to, which the reader reports)."""
    types: dict[str, Any] = {}
    for conn in connections:
        text = getattr(conn.msgdef, "data", "") or ""
        if not text or conn.msgtype in types:
            continue
        try:
            types.update({k: v for k, v in get_types_from_msg(text, conn.msgtype).items() if k not in types})
        except (TypesysError, ValueError, IndexError, KeyError):
            continue
    for name, t in _vision_types().items():
        types.setdefault(name, t)
    try:
        return _humble_with(types)
    except TypesysError:  # the bag's definitions clash among themselves: read with kbrec's own
        return typestore()


def make_header(frame_id: str, stamp_ns: int) -> Any:
    """A ``std_msgs/Header`` for ``frame_id`` at ``stamp_ns`` nanoseconds."""
    t = typestore().types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id)


def header_ns(header: Any) -> int:
    """A header's stamp in nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
