"""Cleaning, scale checks, thinning and levelling on the floor, on rendered clouds moved into sensor-like frames."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from kbrec.perception import Cloud, CloudError, CloudWarning, default_params, prepare
from tests.perception.conftest import rotation


def test_a_tilted_and_shifted_cloud_is_levelled_on_its_floor(table_frames, tabletop) -> None:
    cloud = table_frames[0].cloud
    r = rotation("x", 15) @ rotation("y", -8)  # a sensor mounted a little askew
    moved = Cloud(cloud.points @ r.T + np.array([0.3, -2.0, 1.1]), cloud.colors, cloud.truth, "moved")
    params = default_params(tabletop, voxel_size=0.02)
    prepared = prepare(moved, params, voxel_size=0.02)
    floor_points = prepared.cloud.points[prepared.cloud.points[:, 2] < 0.05]
    assert len(floor_points) > 0.3 * len(prepared.cloud)
    assert abs(np.median(floor_points[:, 2])) < 0.01
    # The levelling recovers the inverse rotation up to a turn about z: the true up maps to +z.
    np.testing.assert_allclose(prepared.transform[:3, :3] @ r @ np.array([0, 0, 1.0]), [0, 0, 1], atol=0.01)


def test_camera_frame_cloud_needs_its_up_direction(table_frames, tabletop) -> None:
    cam = table_frames[0].camera
    cloud = table_frames[0].cloud
    camera_frame = Cloud(cam.to_camera(cloud.points), None, None, "camera.ply")  # x right, y down, z forward
    params = default_params(tabletop, up=(0.0, -1.0, 0.0))
    prepared = prepare(camera_frame, params, voxel_size=0.02)
    z = prepared.cloud.points[:, 2]
    assert np.percentile(z, 2) > -0.05 and np.percentile(z, 98) > 0.6  # floor at 0, the table top above


def test_invalid_points_are_dropped_and_reported(tabletop) -> None:
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-2, 2, (4000, 2)), np.zeros(4000)]
    pts[:100] = np.nan
    pts[100:110, 1] = np.inf
    prepared = prepare(Cloud(pts, source="scan.ply"), default_params(tabletop, voxel_size=0.05))
    assert prepared.notes[0] == "dropped 110 of 4000 points with NaN or infinite coordinates"
    assert prepared.notes[1].startswith("levelled on the floor (z = 0)")  # a 4 m plane is no table top


@pytest.mark.parametrize("points, message", [
    (np.zeros((0, 3)), r"scan.ply: the point cloud is empty"),
    (np.full((50, 3), np.nan), r"scan.ply: all 50 points are NaN or infinite"),
    (np.random.default_rng(0).uniform(0, 3000, (5000, 3)), r"in millimetres [0-9.]+ m \(scale=0.001"),
    (np.random.default_rng(0).uniform(0, 0.001, (500, 3)), r"spans only 0.0010 units"),
])
def test_unusable_clouds_fail_clearly(points, message, tabletop) -> None:
    with pytest.raises(CloudError, match=message):
        prepare(Cloud(points, source="scan.ply"), default_params(tabletop))


def test_millimetre_cloud_works_with_its_scale(table_frames, tabletop) -> None:
    cloud = table_frames[0].cloud
    mm = Cloud(cloud.points * 1000.0, None, None, "mm.ply")
    prepared = prepare(mm, default_params(tabletop, scale=0.001), voxel_size=0.02)
    assert 0.5 < np.percentile(prepared.cloud.points[:, 2], 95) < 1.2


def test_a_cloud_without_a_floor_says_how_to_go_on(tabletop) -> None:
    rng = np.random.default_rng(0)
    wall = np.c_[rng.uniform(-1, 1, 20000), np.zeros(20000), rng.uniform(0, 2, 20000)]
    with pytest.raises(CloudError, match=r"no floor plane found.*--transform.*--no-level"):
        prepare(Cloud(wall, source="wall.ply"), default_params(tabletop, voxel_size=0.02))
    levelled = prepare(Cloud(wall, source="wall.ply"), default_params(tabletop, voxel_size=0.02, level="none"))
    assert np.allclose(levelled.transform, np.eye(4))


def test_huge_clouds_are_thinned_with_a_warning(tabletop) -> None:
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-2, 2, (50_000, 2)), rng.normal(0, 0.002, 50_000)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        prepared = prepare(Cloud(pts, source="big.ply"), default_params(tabletop, voxel_size=0.05, max_points=20_000))
    assert any(issubclass(w.category, CloudWarning) and "randomly thinned to 20000" in str(w.message) for w in caught)
    assert len(prepared.raw) == 20_000


def test_parameters_are_checked_by_name() -> None:
    with pytest.raises(ValueError, match="mode not supported: 'voxels'"):
        default_params(mode="voxels")
    with pytest.raises(ValueError, match=r"The 'voxel_size' segmentation parameter must be a positive number. Got -1"):
        default_params(mode="tabletop", voxel_size=-1)
    with pytest.raises(ValueError, match="unknown segmentation parameter"):
        default_params(mode="tabletop", voxelsize=0.01)
