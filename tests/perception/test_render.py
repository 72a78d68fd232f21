"""The renderer: ray-cast returns lie on the objects they are labelled with, occlusion, noise and colours."""

from __future__ import annotations

import numpy as np

from kbrec.geometry import Camera
from kbrec.perception import hue_variation, render_scene, scene_camera, shape_mesh, default_params


def test_exact_returns_lie_inside_their_objects_box(table_scenes, tabletop) -> None:
    frame = render_scene(table_scenes, tabletop, scene=0, noise=0.0, random_state=0)
    prims = table_scenes.primitives
    lo = int(table_scenes.node_ptr[0])
    for k in np.flatnonzero(frame.visible_points):
        p = frame.cloud.points[frame.cloud.truth == k]
        local = (p - prims.centroid[lo + k]) @ prims.axes[lo + k]
        assert np.all(np.abs(local) <= prims.extents[lo + k] / 2 + 1e-4)


def test_only_what_the_camera_sees_returns(table_scenes, tabletop) -> None:
    cam = scene_camera(table_scenes, 0)
    frame = render_scene(table_scenes, tabletop, cam, scene=0, noise=0.0, random_state=0)
    assert len(frame.cloud) <= cam.width * cam.height
    assert cam.in_view(frame.cloud.points, margin=-1).all()
    assert np.all(np.linalg.norm(frame.cloud.points - np.asarray(cam.position), axis=1) <= cam.max_range + 0.05)
    away = Camera(cam.position, tuple(2 * np.asarray(cam.position) - np.asarray(cam.target)))
    assert render_scene(table_scenes, tabletop, away, scene=0, random_state=0).visible_points.sum() == 0


def test_depth_noise_grows_with_distance(table_scenes, tabletop) -> None:
    exact = render_scene(table_scenes, tabletop, scene=0, noise=0.0, colors=False, random_state=0)
    noisy = render_scene(table_scenes, tabletop, scene=0, noise=1.0, colors=False, random_state=0)
    assert len(exact.cloud) == len(noisy.cloud)
    err = np.linalg.norm(noisy.cloud.points - exact.cloud.points, axis=1)
    dist = np.linalg.norm(exact.cloud.points - np.asarray(exact.camera.position), axis=1)
    near, far = dist < np.percentile(dist, 20), dist > np.percentile(dist, 80)
    assert err[far].std() > 2 * err[near].std()


def test_colour_spread_follows_the_sampled_colour_variation(home) -> None:
    from kbrec.synth import SceneGenerator

    batch = SceneGenerator(home, random_state=2).sample(3)
    frame = render_scene(batch, home, scene=0, noise=0.0, random_state=0)
    params = default_params(home)
    lo = int(batch.node_ptr[0])
    sampled = batch.measured["colorHueVariation"][lo:int(batch.node_ptr[1])]
    checked = 0
    for k in np.flatnonzero((frame.visible_points > 300) & np.isfinite(sampled) & (sampled < 0.3)):
        measured = hue_variation(frame.cloud, np.flatnonzero(frame.cloud.truth == k), params)
        assert abs(measured - sampled[k]) < 0.05 + 0.2 * sampled[k]
        checked += 1
    assert checked >= 2


def test_shape_models_fit_their_box() -> None:
    axes = np.eye(3)
    for shape in ("boxShape", "cylinderShape", "bowlShape", "mugShape", "cutleryShape"):
        v, f = shape_mesh(shape, np.array([1.0, 2.0, 3.0]), axes, np.array([0.2, 0.1, 0.05]))
        assert f.max() < len(v)
        np.testing.assert_allclose(v.max(axis=0) - v.min(axis=0), [0.2, 0.1, 0.05], atol=1e-9)


def test_the_sensor_view_is_the_frame_in_the_cameras_frame_with_its_pose(table_frames) -> None:
    """What a posed camera hands on: its own frame's points (forward is +z, every point in front) and the pose that
    takes them back to the world, with the sensor at the pose's origin."""
    frame = table_frames[0]
    seen, pose = frame.sensor_view()
    assert (seen.points[:, 2] > 0).all()
    back = seen.points @ pose[:3, :3].T + pose[:3, 3]
    np.testing.assert_allclose(back, frame.cloud.points, atol=1e-9)
    np.testing.assert_allclose(pose[:3, 3], frame.camera.position)
    np.testing.assert_array_equal(seen.truth, frame.cloud.truth)
