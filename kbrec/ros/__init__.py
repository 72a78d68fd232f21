"""ROS 2 bags in and out, without a ROS installation (rosbags): PointCloud2, tf, vision_msgs detections and RViz
markers as arrays, bags in both storage formats, and replaying a bag through the online world model."""

from kbrec.ros._bag import STORAGES, InputBag, OutputBag
from kbrec.ros._errors import BagError, MessageError
from kbrec.ros._frames import Perceived, blind_camera, perceive_cloud, perceive_detections, sensor_camera
from kbrec.ros._markers import BOX_NAMESPACE, LABEL_NAMESPACE, anchor_markers, marker_id
from kbrec.ros._perception import PerceptionJob, Seen, perceive_frames
from kbrec.ros._pointcloud import CloudArrays, cloud_from_msg, cloud_to_msg
from kbrec.ros._replay import DETECTIONS_TOPIC, LEVEL_FRAME, MARKERS_TOPIC, STAGES, ReplayReport, replay_bag
from kbrec.ros._tf import HISTORY_NS, WORLD_FRAMES, TransformBuffer, pose_matrix, transform_matrix, transforms_from_msg
from kbrec.ros._typestore import (
    DETECTION3D_ARRAY,
    MARKER_ARRAY,
    POINTCLOUD2,
    TF_MESSAGE,
    VISION_MSGS,
    bag_typestore,
    header_ns,
    make_header,
    typestore,
)
from kbrec.ros._vision import anchors_to_detections, box_pose, detections_from_msg

__all__ = [
    "BOX_NAMESPACE",
    "BagError",
    "CloudArrays",
    "DETECTION3D_ARRAY",
    "DETECTIONS_TOPIC",
    "HISTORY_NS",
    "InputBag",
    "LABEL_NAMESPACE",
    "LEVEL_FRAME",
    "MARKERS_TOPIC",
    "MARKER_ARRAY",
    "MessageError",
    "OutputBag",
    "POINTCLOUD2",
    "PerceptionJob",
    "Perceived",
    "ReplayReport",
    "Seen",
    "STAGES",
    "STORAGES",
    "TF_MESSAGE",
    "TransformBuffer",
    "VISION_MSGS",
    "WORLD_FRAMES",
    "anchor_markers",
    "anchors_to_detections",
    "bag_typestore",
    "blind_camera",
    "box_pose",
    "cloud_from_msg",
    "cloud_to_msg",
    "detections_from_msg",
    "header_ns",
    "make_header",
    "marker_id",
    "perceive_cloud",
    "perceive_detections",
    "perceive_frames",
    "pose_matrix",
    "replay_bag",
    "sensor_camera",
    "transform_matrix",
    "transforms_from_msg",
    "typestore",
]
