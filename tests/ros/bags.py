"""Building ROS 2 test bags from rendered synthetic frames: organised camera-frame clouds with NaN holes, the tf tree
of a robot carrying the camera, and a detector's Detection3DArray of a scene's true boxes."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader, Writer

from kbrec.geometry import Camera
from kbrec.perception import RenderedFrame
from kbrec.ros import (
    DETECTION3D_ARRAY,
    POINTCLOUD2,
    STORAGES,
    TF_MESSAGE,
    box_pose,
    cloud_to_msg,
    make_header,
    typestore,
)
from kbrec.scenes import SceneBatch

CAMERA_FRAME = "camera_color_optical_frame"
T0 = 1_700_000_000_000_000_000  # the bags' first frame, ns
STEP = 200_000_000  # 5 frames/s

# The camera's mount on the robot: 1.2 m up, looking forward (x) and down 30 degrees, as an optical frame.
_tilt = np.radians(30.0)
_forward = np.array([np.cos(_tilt), 0.0, -np.sin(_tilt)])
_right = np.array([0.0, -1.0, 0.0])
BASE_TO_CAMERA = np.eye(4)
BASE_TO_CAMERA[:3, :3] = np.stack([_right, np.cross(_forward, _right), _forward], axis=1)
BASE_TO_CAMERA[:3, 3] = (0.1, 0.0, 1.2)


def camera_pose(camera: Camera) -> np.ndarray:
    """The camera's optical frame in the world (4x4): its axes are kbrec's camera axes (x right, y down, z ahead)."""
    out = np.eye(4)
    out[:3, :3] = camera.rotation
    out[:3, 3] = camera.position
    return out


def organised(frame: RenderedFrame) -> tuple[np.ndarray, np.ndarray | None]:
    """A rendered frame as its camera delivers it: one point per pixel (NaN where the ray hit nothing), in the
    optical frame, row by row; and the colours (0 in the holes)."""
    cloud = frame.organised()
    return frame.camera.to_camera(cloud.points), cloud.colors


def cloud_message(frame: RenderedFrame, stamp: int, *, colors: bool = True) -> Any:
    points, rgb = organised(frame)
    return cloud_to_msg(points, rgb if colors else None, shape=(frame.camera.height, frame.camera.width),
                        frame_id=CAMERA_FRAME, stamp=stamp)


def tf_message(edges: Iterable[tuple[str, str, np.ndarray]], stamp: int) -> Any:
    """A TFMessage of (parent, child, child-to-parent 4x4) edges."""
    from scipy.spatial.transform import Rotation

    t = typestore().types
    out = []
    for parent, child, m in edges:
        x, y, z, w = Rotation.from_matrix(m[:3, :3]).as_quat()
        out.append(t["geometry_msgs/msg/TransformStamped"](
            header=make_header(parent, stamp), child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=float(m[0, 3]), y=float(m[1, 3]), z=float(m[2, 3])),
                rotation=t["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w)))))
    return t["tf2_msgs/msg/TFMessage"](transforms=out)


def robot_tf(camera: Camera, stamp: int) -> Any:
    """/tf for a frame: map -> odom (identity) -> base_link, placed so that the mounted camera is ``camera``."""
    base = camera_pose(camera) @ np.linalg.inv(BASE_TO_CAMERA)
    return tf_message([("map", "odom", np.eye(4)), ("odom", "base_link", base)], stamp)


def static_tf(stamp: int) -> Any:
    return tf_message([("base_link", CAMERA_FRAME, BASE_TO_CAMERA)], stamp)


def detection_array(batch: SceneBatch, objects: Iterable[int], stamp: int, *, frame_id: str = "map",
                    score: float = 0.8, track: bool = True, to_frame: np.ndarray | None = None) -> Any:
    """A detector's view of some true objects of scene 0: their boxes (moved by the world-to-``frame_id`` 4x4
    ``to_frame`` when given), the true class at ``score`` and the rest of the mass on the next class, the object's id
    as the detection id."""
    t = typestore().types
    names = batch.class_names
    header = make_header(frame_id, stamp)
    p = batch.primitives
    m = np.eye(4) if to_frame is None else to_frame
    out = []
    for i in objects:
        label = names[int(batch.labels[i])]
        other = names[(int(batch.labels[i]) + 1) % len(names)]
        pose = box_pose(m[:3, :3] @ p.centroid[i] + m[:3, 3], m[:3, :3] @ p.axes[i])
        results = [t["vision_msgs/msg/ObjectHypothesisWithPose"](
            hypothesis=t["vision_msgs/msg/ObjectHypothesis"](class_id=c, score=s),
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)))
            for c, s in ((label, score), (other, 1.0 - score))]
        size = t["geometry_msgs/msg/Vector3"](x=float(p.extents[i, 0]), y=float(p.extents[i, 1]), z=float(p.extents[i, 2]))
        out.append(t["vision_msgs/msg/Detection3D"](header=header, results=results, id=str(batch.object_ids[i]) if track else "",
                                                    bbox=t["vision_msgs/msg/BoundingBox3D"](center=pose, size=size)))
    return t["vision_msgs/msg/Detection3DArray"](header=header, detections=out)


def robot_bag(path: Path, views, storage: str = "sqlite3", *, tf_from: int = 0) -> Path:
    """The robot's bag: the camera mount on /tf_static, the robot's pose on /tf (from frame ``tf_from`` on),
    organised colour clouds."""
    messages = []
    for f, frame in enumerate(views):
        t = T0 + f * STEP
        if f == tf_from:  # the tf tree begins here: the frames before it have no transform
            messages.append(("/tf_static", TF_MESSAGE, static_tf(t), t))
        if f >= tf_from:
            messages.append(("/tf", TF_MESSAGE, robot_tf(frame.camera, t), t))
        messages.append(("/camera/depth/points", POINTCLOUD2, cloud_message(frame, t), t + 5_000_000))
    return write_bag(path, messages, storage=storage)


def write_bag(path: Path, messages: Iterable[tuple[str, str, Any, int]], *, storage: str = "sqlite3") -> Path:
    """A bag of (topic, message type, message, bag time ns), written with rosbags' own writer."""
    store = typestore()
    with Writer(path, version=8, storage_plugin=STORAGES[storage]) as w:
        conns: dict[str, Any] = {}
        for topic, msgtype, msg, stamp in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], stamp, store.serialize_cdr(msg, msgtype))
    return path


def read_bag(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of a bag, decoded, by topic: (bag time, message)."""
    store = typestore()
    out: dict[str, list[tuple[int, Any]]] = {}
    with Reader(path) as r:
        for conn, stamp, raw in r.messages():
            out.setdefault(conn.topic, []).append((stamp, store.deserialize_cdr(raw, conn.msgtype)))
    return out


def tree_digest(path: Path) -> dict[str, bytes]:
    """Every file under ``path`` with its bytes (to show a bag was not changed)."""
    return {str(f.relative_to(path)): f.read_bytes() for f in sorted(path.rglob("*")) if f.is_file()} if path.is_dir() \
        else {path.name: path.read_bytes()}


__all__ = ["BASE_TO_CAMERA", "CAMERA_FRAME", "DETECTION3D_ARRAY", "POINTCLOUD2", "STEP", "T0", "TF_MESSAGE",
           "camera_pose", "cloud_message", "detection_array", "organised", "read_bag", "robot_tf", "static_tf",
           "tf_message", "tree_digest", "write_bag"]
