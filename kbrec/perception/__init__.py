"""Perception: point clouds (open3d) into the primitives of the scene format, synthetic depth frames rendered from
generated scenes, and a local recogniser on point descriptors whose confidences feed the CRF."""

from kbrec.perception._cloud import Cloud, CloudError, read_cloud, read_rgbd, write_cloud
from kbrec.perception._descriptors import DESCRIPTOR_NAMES, describe_segments, descriptor_graphs
from kbrec.perception._local import (
    PointCloudRecognizer,
    RenderedObjects,
    rendered_objects,
    train_point_recognizer,
    upright_frame,
)
from kbrec.perception._measure import MEASUREMENTS, hue_variation, planarity
from kbrec.perception._memory import retain_freed_memory
from kbrec.perception._noise import DEPTH_NOISE, depth_sigma
from kbrec.perception._params import SegmentationParams, default_params
from kbrec.perception._plot import pixel_segments, plot_segmentation
from kbrec.perception._prepare import CloudWarning, PreparedCloud, ReferencePlane, find_floor, find_reference, prepare
from kbrec.perception._render import SHAPE_MODELS, RenderedFrame, render_scene, scene_camera, shape_mesh
from kbrec.perception._segment import Segmentation, min_area_rectangle, segment, segment_prepared
from kbrec.perception._truth import SegmentationQuality, label_segments, match_truth

__all__ = [
    "DEPTH_NOISE",
    "DESCRIPTOR_NAMES",
    "PointCloudRecognizer",
    "RenderedObjects",
    "Cloud",
    "CloudError",
    "CloudWarning",
    "MEASUREMENTS",
    "PreparedCloud",
    "ReferencePlane",
    "RenderedFrame",
    "SHAPE_MODELS",
    "SegmentationParams",
    "Segmentation",
    "SegmentationQuality",
    "default_params",
    "depth_sigma",
    "describe_segments",
    "descriptor_graphs",
    "find_floor",
    "find_reference",
    "hue_variation",
    "label_segments",
    "match_truth",
    "pixel_segments",
    "plot_segmentation",
    "min_area_rectangle",
    "planarity",
    "prepare",
    "read_cloud",
    "read_rgbd",
    "render_scene",
    "rendered_objects",
    "retain_freed_memory",
    "scene_camera",
    "segment",
    "segment_prepared",
    "shape_mesh",
    "train_point_recognizer",
    "upright_frame",
    "write_cloud",
]
