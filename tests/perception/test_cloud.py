"""Reading and writing point clouds and RGB-D frames with open3d, and the errors on bad files."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from kbrec.perception import Cloud, CloudError, read_cloud, read_rgbd, write_cloud


def test_ply_round_trip_keeps_colours_and_truth(tmp_path, table_frames) -> None:
    cloud = table_frames[0].cloud
    path = write_cloud(tmp_path / "frame.ply", cloud)
    back = read_cloud(path)
    assert len(back) == len(cloud)
    np.testing.assert_allclose(back.points, cloud.points, atol=1e-5)  # stored as float32
    np.testing.assert_allclose(back.colors, cloud.colors, atol=1e-6)
    np.testing.assert_array_equal(back.truth, cloud.truth)
    assert not list(tmp_path.glob(".*tmp*")), "no temporary file left behind"


@pytest.mark.parametrize("suffix", [".pcd", ".xyz", ".xyzrgb"])
def test_other_formats_read_through_open3d(tmp_path, suffix) -> None:
    rng = np.random.default_rng(0)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rng.uniform(0, 1, (500, 3))))
    pc.colors = o3d.utility.Vector3dVector(rng.uniform(0, 1, (500, 3)))
    o3d.io.write_point_cloud(str(tmp_path / f"c{suffix}"), pc)
    back = read_cloud(tmp_path / f"c{suffix}")
    assert len(back) == 500
    np.testing.assert_allclose(back.points, np.asarray(pc.points), atol=1e-4)


def test_rgbd_frame_back_projects_into_an_organised_cloud(tmp_path) -> None:
    depth = np.full((48, 64), 1500, dtype=np.uint16)  # a wall 1.5 m in front of the camera
    depth[:, :8] = 0  # no return
    o3d.io.write_image(str(tmp_path / "d.png"), o3d.geometry.Image(depth))
    (tmp_path / "k.json").write_text(json.dumps({"fx": 50.0, "fy": 50.0, "cx": 31.5, "cy": 23.5}))
    cloud = read_rgbd(tmp_path / "d.png", tmp_path / "k.json")
    assert cloud.grid == (48, 64) and len(cloud) == 48 * 64  # one point per pixel, as a driver writes it
    image = cloud.points.reshape(48, 64, 3)
    assert np.isnan(image[:, :8]).all() and np.isfinite(image[:, 8:]).all()  # no return: NaN, in place
    np.testing.assert_allclose(image[:, 8:, 2], 1.5, atol=1e-6)
    valid = image[:, 8:].reshape(-1, 3)
    assert valid[:, 0].min() < 0 < valid[:, 0].max()


def test_rgbd_pair_gives_an_organised_coloured_cloud(tmp_path) -> None:
    depth = np.full((48, 64), 1500, dtype=np.uint16)
    depth[:, :8] = 0
    rgb = np.zeros((48, 64, 3), dtype=np.uint8)
    rgb[..., 0] = 200
    o3d.io.write_image(str(tmp_path / "d.png"), o3d.geometry.Image(depth))
    o3d.io.write_image(str(tmp_path / "c.png"), o3d.geometry.Image(rgb))
    (tmp_path / "k.json").write_text(json.dumps({"fx": 50.0, "fy": 50.0, "cx": 31.5, "cy": 23.5}))
    cloud = read_rgbd(tmp_path / "d.png", tmp_path / "k.json", color=tmp_path / "c.png")
    assert cloud.grid == (48, 64) and cloud.colors.shape == (48 * 64, 3)
    valid = np.isfinite(cloud.points).all(axis=1)
    np.testing.assert_allclose(cloud.colors[valid], [[200 / 255, 0, 0]] * int(valid.sum()), atol=1e-6)


def test_bad_files_name_the_file_and_the_fix(tmp_path) -> None:
    with pytest.raises(CloudError, match="no such point-cloud file"):
        read_cloud(tmp_path / "missing.ply")
    (tmp_path / "scan.obj").write_text("v 0 0 0\n")
    with pytest.raises(CloudError, match=r"scan.obj: unknown point-cloud type '.obj'; use .ply"):
        read_cloud(tmp_path / "scan.obj")
    (tmp_path / "empty.ply").write_bytes(b"")
    with pytest.raises(CloudError, match="empty.ply: no points could be read"):
        read_cloud(tmp_path / "empty.ply")
    (tmp_path / "garbage.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\nnot numbers\n")
    with pytest.raises(CloudError, match="garbage.ply"):
        read_cloud(tmp_path / "garbage.ply")
    (tmp_path / "k.json").write_text(json.dumps({"fx": 50.0}))
    o3d.io.write_image(str(tmp_path / "d.png"), o3d.geometry.Image(np.ones((4, 4), np.uint16)))
    with pytest.raises(CloudError, match="missing or non-numeric fy, cx, cy"):
        read_rgbd(tmp_path / "d.png", tmp_path / "k.json")
    with pytest.raises(CloudError, match="writes point clouds as .ply"):
        write_cloud(tmp_path / "x.pcd", Cloud(np.zeros((3, 3))))
