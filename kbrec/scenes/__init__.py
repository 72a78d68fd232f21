"""Scenes: the block-diagonal SceneBatch and the versioned JSON Lines scene file with its JSON Schema."""

from kbrec.scenes._batch import SceneBatch
from kbrec.scenes._feature_map import FeatureMap, load_feature_map
from kbrec.scenes._summary import summarise_scene_file
from kbrec.scenes._check import COORDINATE_LIMIT, FORMAT, VERSION, schema
from kbrec.scenes._read import ReadReport, SceneFileError, iter_scene_batches, read_header, read_scenes
from kbrec.scenes._write import make_header, scene_dicts, write_scene_dicts, write_scenes

__all__ = [
    "COORDINATE_LIMIT",
    "FORMAT",
    "FeatureMap",
    "VERSION",
    "ReadReport",
    "SceneBatch",
    "SceneFileError",
    "iter_scene_batches",
    "load_feature_map",
    "make_header",
    "read_header",
    "read_scenes",
    "scene_dicts",
    "schema",
    "summarise_scene_file",
    "write_scene_dicts",
    "write_scenes",
]
