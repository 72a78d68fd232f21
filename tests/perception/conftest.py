"""Rendered synthetic frames with known ground truth, shared by the perception tests (rendering is real ray casting)."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.perception import PointCloudRecognizer, RenderedFrame, render_scene, rendered_objects, scene_camera
from kbrec.scenes import SceneBatch
from kbrec.synth import SceneGenerator


@pytest.fixture(scope="session")
def tabletop():
    return load_domain("tabletop")


@pytest.fixture(scope="session")
def office():
    return load_domain("office")


@pytest.fixture(scope="session")
def home():
    return load_domain("home")


@pytest.fixture(scope="session")
def table_scenes(tabletop) -> SceneBatch:
    return SceneGenerator(tabletop, random_state=11).sample(6)


@pytest.fixture(scope="session")
def table_frames(tabletop, table_scenes) -> list[RenderedFrame]:
    return [render_scene(table_scenes, tabletop, scene_camera(table_scenes, s, azimuth=0.7 * s), scene=s, random_state=s)
            for s in range(table_scenes.n_scenes)]


@pytest.fixture(scope="session")
def point_data(tabletop):
    """Descriptors of rendered objects: a training and a held-out set from different scenes."""
    return rendered_objects(tabletop, 14, views=2, random_state=0), rendered_objects(tabletop, 5, views=2, random_state=1)


@pytest.fixture(scope="session")
def point_model(point_data) -> PointCloudRecognizer:
    return PointCloudRecognizer(random_state=0).fit(point_data[0].graphs)


def rotation(axis: str, degrees: float) -> np.ndarray:
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]
