"""Shared by the ROS tests: the tabletop domain and its scenes (the perception tests' fixtures), a cheap anchoring
matcher and CRF, and rendered organised frames of one table seen from a robot going round it."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec.anchoring import train_crf, train_matcher
from kbrec.perception import RenderedFrame, render_scene, scene_camera
from tests.perception.conftest import table_scenes, tabletop  # noqa: F401 - fixtures shared with perception

FRAME_AZIMUTHS = (0.0, 0.25, 0.5)


@pytest.fixture(scope="session")
def matcher(tabletop):  # noqa: F811
    return train_matcher(tabletop, n_scenes=60, random_state=0)


@pytest.fixture(scope="session")
def crf(tabletop):  # noqa: F811
    return train_crf(tabletop, n_scenes=300, random_state=0)


@pytest.fixture(scope="session")
def table_views(tabletop, table_scenes) -> list[RenderedFrame]:  # noqa: F811
    """Scene 0 of the shared table scenes, 640x480, from three stops a robot makes going round it."""
    return [render_scene(table_scenes, tabletop, scene_camera(table_scenes, 0, azimuth=a), scene=0, random_state=i)
            for i, a in enumerate(FRAME_AZIMUTHS)]


def truth_boxes(batch, scene: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Centroids and class names of a scene's true objects."""
    lo, hi = int(batch.node_ptr[scene]), int(batch.node_ptr[scene + 1])
    return batch.primitives.centroid[lo:hi], np.array([batch.class_names[i] for i in batch.labels[lo:hi]])
