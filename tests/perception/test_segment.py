"""Segmentation on rendered frames whose ground truth is known: objects recovered, the table top, patches."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec.geometry import horizontal_extents
from kbrec.perception import (
    Cloud,
    CloudError,
    default_params,
    match_truth,
    min_area_rectangle,
    render_scene,
    scene_camera,
    segment,
)
from kbrec.synth import SceneGenerator


def test_table_objects_are_recovered_as_one_primitive_each(table_frames, tabletop) -> None:
    found = total = 0
    for frame in table_frames:
        seg = segment(frame.cloud, default_params(tabletop))
        f, t = match_truth(seg, frame.visible_points).recovered(200)
        found, total = found + f, total + t
    assert total >= 40
    # Over many frames the benchmark measures ~90 %; these six cluttered tables are harder than average.
    assert found / total >= 0.75, f"{found}/{total} recovered"


def test_boxes_measure_the_objects_they_recover(table_frames, table_scenes, tabletop) -> None:
    frame = table_frames[1]
    seg = segment(frame.cloud, default_params(tabletop))
    q = match_truth(seg, frame.visible_points)
    lo = int(table_scenes.node_ptr[1])
    matched = np.flatnonzero(q.segment_object >= 0)
    assert len(matched) >= 5
    _, _, h_seg = horizontal_extents(seg.scene.primitives.take(matched))
    _, _, h_true = horizontal_extents(table_scenes.primitives.take(lo + q.segment_object[matched]))
    # Heights are measured from the table top to the highest return: within a few millimetres for the objects seen.
    assert np.median(np.abs(h_seg - h_true)) < 0.006


def test_the_table_top_becomes_the_scene_support(table_frames, table_scenes, tabletop) -> None:
    for s, frame in enumerate(table_frames[:3]):
        seg = segment(frame.cloud, default_params(tabletop))
        centre = seg.scene.supports.centre[0]
        true_centre = table_scenes.supports.centre[s]
        assert abs(centre[2] - true_centre[2]) < 0.01
        # Only part of the table is in view, so its polygon lies within the true one, near the camera.
        true_area = _area(table_scenes.supports.polygon[s])
        assert 0.3 * true_area < _area(seg.scene.supports.polygon[0]) < 1.05 * true_area


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_segmentation_is_deterministic(table_frames, tabletop) -> None:
    a = segment(table_frames[2].cloud, default_params(tabletop))
    b = segment(table_frames[2].cloud, default_params(tabletop))
    np.testing.assert_array_equal(a.segment_of, b.segment_of)
    np.testing.assert_allclose(a.scene.primitives.centroid, b.scene.primitives.centroid)


def test_office_frames_become_planar_patches(office) -> None:
    batch = SceneGenerator(office, random_state=3).sample(6)
    found = total = 0
    for s in range(batch.n_scenes):
        frame = render_scene(batch, office, scene=s, random_state=s)
        seg = segment(frame.cloud, default_params(office), transform=np.eye(4))
        assert seg.scene.primitives.is_patch.all()
        q = match_truth(seg, frame.visible_points)
        f, t = q.recovered(200)
        found, total = found + f, total + t
        lo = int(batch.node_ptr[s])
        for i in np.flatnonzero(q.segment_object >= 0):  # matched patches have the true plane's orientation
            n_seg = seg.scene.primitives.axes[i, :, 2]
            n_true = batch.primitives.axes[lo + q.segment_object[i], :, 2]
            assert abs(n_seg @ n_true) > np.cos(np.radians(10))
    assert found / total >= 0.8, f"{found}/{total} recovered"


def test_patches_are_written_with_their_polygon_and_read_back(office, tmp_path) -> None:
    from kbrec.scenes import make_header, read_scenes, write_scene_dicts

    batch = SceneGenerator(office, random_state=3).sample(1)
    seg = segment(render_scene(batch, office, random_state=0).cloud, default_params(office), transform=np.eye(4))
    write_scene_dicts(tmp_path / "s.jsonl", seg.scene_dicts(), make_header("office", office.class_names))
    back = read_scenes(tmp_path / "s.jsonl")
    np.testing.assert_allclose(back.primitives.extents, seg.scene.primitives.extents, atol=1e-5)
    np.testing.assert_allclose(back.primitives.area, seg.scene.primitives.area, rtol=1e-4)
    for poly, i in zip(seg.polygons, range(seg.n_segments)):
        n = seg.scene.primitives.axes[i, :, 2]
        assert poly.shape[0] >= 3 and np.allclose((poly - seg.scene.primitives.centroid[i]) @ n, 0, atol=1e-6)


def test_home_segments_carry_measured_planarity_and_hue_variation(home) -> None:
    batch = SceneGenerator(home, random_state=5).sample(2)
    frame = render_scene(batch, home, scene=1, random_state=0)
    seg = segment(frame.cloud, default_params(home), transform=np.eye(4), measured=home.measured_quantities)
    assert seg.n_segments >= 3
    for name in ("planarity", "colorHueVariation"):
        values = seg.scene.measured[name]
        assert np.isfinite(values).mean() > 0.8
        assert np.nanmin(values) >= 0 and np.nanmax(values) <= 1


def test_no_table_in_view_is_a_clear_error(tabletop) -> None:
    rng = np.random.default_rng(0)
    floor = np.c_[rng.uniform(-2, 2, (30000, 2)), rng.normal(0, 0.002, 30000)]
    with pytest.raises(CloudError, match=r"floor.ply: no table top found"):
        segment(Cloud(floor, source="floor.ply"), default_params(tabletop))


def test_a_table_with_nothing_on_it_gives_an_empty_scene(tabletop, table_scenes) -> None:
    empty = table_scenes.scene(0)
    from dataclasses import replace

    from kbrec.geometry import Primitives

    none = replace(empty, node_ptr=np.array([0, 0]), object_ids=empty.object_ids[:0], labels=empty.labels[:0],
                   primitives=Primitives.concatenate([empty.primitives.take(np.arange(0))]), measured={},
                   track_ids=empty.track_ids[:0])
    frame = render_scene(none, tabletop, scene_camera(none, 0), random_state=0)
    seg = segment(frame.cloud, default_params(tabletop))
    assert seg.n_segments == 0 and seg.scene.supports.present[0]


def test_min_area_rectangle_of_a_rotated_rectangle() -> None:
    rng = np.random.default_rng(0)
    local = rng.uniform([-0.5, -0.2], [0.5, 0.2], (2000, 2))
    a = np.radians(30)
    xy = local @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]) + [2.0, -1.0]
    centre, size, angle, hull = min_area_rectangle(xy)
    np.testing.assert_allclose(size, [1.0, 0.4], atol=0.01)
    np.testing.assert_allclose(centre, [2.0, -1.0], atol=0.01)
    assert abs(np.mod(angle - a + np.pi / 2, np.pi) - np.pi / 2) < 0.01


@pytest.fixture(scope="module")
def waiter_sequence(tabletop) -> list:
    """Consecutive organised frames of a robot walking round one table (camera frame, ground truth per pixel), with
    their camera-to-world transforms."""
    from kbrec.simulation import waiter_cameras

    batch = SceneGenerator(tabletop, random_state=5).sample(1)
    out = []
    for i, cam in enumerate(waiter_cameras(batch, 0, 6, np.random.default_rng(3))):
        frame = render_scene(batch, tabletop, cam, scene=0, random_state=i)
        cloud = frame.organised()
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = cam.rotation, cam.position
        out.append((Cloud(cam.to_camera(cloud.points), cloud.colors, cloud.truth, "frame", cloud.grid), pose,
                    frame.visible_points))
    return out


def test_a_tracked_table_top_segments_as_a_searched_one(waiter_sequence, tabletop) -> None:
    params = default_params(tabletop)
    previous, moved = None, []
    for cloud, pose, visible in waiter_sequence:
        searched = segment(cloud, params, transform=pose)
        tracked = segment(cloud, params, transform=pose, previous_support=previous)
        previous = tracked.support_plane
        assert searched.n_segments == tracked.n_segments >= 5
        assert match_truth(tracked, visible).recovered(200) == match_truth(searched, visible).recovered(200)
        np.testing.assert_allclose(tracked.support_plane, searched.support_plane, atol=1e-3)
        assert abs(tracked.scene.supports.centre[0, 2] - searched.scene.supports.centre[0, 2]) < 1e-3
        # The top's outline is fitted on other inliers: an object at its edge may keep a few points more or less.
        moved.append(np.abs(tracked.scene.primitives.centroid - searched.scene.primitives.centroid).max(axis=1))
    moved = np.concatenate(moved)
    assert np.median(moved) < 1e-4 and moved.max() < 0.02


def test_a_table_top_that_no_longer_fits_is_searched_for(waiter_sequence, tabletop) -> None:
    from dataclasses import replace

    from kbrec.perception import prepare
    from kbrec.perception._segment import _tracked_support

    params = default_params(tabletop)
    cloud, pose, _ = waiter_sequence[0]
    truth = segment(cloud, params, transform=pose)
    coarse = prepare(cloud, params, transform=pose, voxel_size=params.support_voxel_size).cloud.points
    band = replace(params, ransac_distance=max(params.ransac_distance, 0.6 * params.support_voxel_size))

    def tracked(plane: np.ndarray):
        return _tracked_support(coarse, band, plane, min_height=0.3, min_area=0.1)

    assert abs(tracked(truth.support_plane).height - truth.scene.supports.centre[0, 2]) < 2e-3
    raised = truth.support_plane - np.array([0, 0, 0, 0.1])  # the table 10 cm higher: nothing there
    assert tracked(raised) is None
    centre = truth.scene.supports.centre[0]
    tilted = np.array([np.sin(0.5), 0.0, np.cos(0.5), 0.0])  # through the top's centre, 29 degrees off level
    tilted[3] = -tilted[:3] @ centre
    assert tracked(tilted) is None
    # Given a stale plane, segmentation searches and finds the table as without one.
    again = segment(cloud, params, transform=pose, previous_support=raised)
    np.testing.assert_array_equal(again.support_plane, truth.support_plane)
    np.testing.assert_array_equal(again.segment_of, truth.segment_of)


def test_a_previous_support_that_is_no_plane_is_a_clear_error(waiter_sequence, tabletop) -> None:
    cloud, pose, _ = waiter_sequence[0]
    for bad in ([0.0, 0.0, 1.0], [0.0, 0.0, np.nan, -0.7]):
        with pytest.raises(ValueError, match="previous_support must be a plane's four finite numbers"):
            segment(cloud, default_params(tabletop), transform=pose, previous_support=bad)


def test_planar_patches_keep_their_own_orientation(office) -> None:
    """RANSAC's plane band holds surfaces tilted against each other, and its consensus plane through a table top and
    a seat beside it is tilted to both; each patch is refitted to its own points, so the horizontal surfaces of
    rendered offices (table tops, seats, the floor) come out horizontal within a degree or two (5-11 degrees before,
    enough for recognition to call them unknown: the ontology says 0 +- 1.5)."""
    from kbrec.perception import label_segments

    batch = SceneGenerator(office, random_state=101).sample(6)
    horizontal = [office.class_names.index(c) for c in ("TableTop", "ChairSeat", "Floor")]
    tilts = []
    for k in range(batch.n_scenes):
        frame = render_scene(batch, office, scene_camera(batch, k, azimuth=0.7 * k), scene=k, random_state=k)
        seen, pose = frame.sensor_view()
        seg = segment(seen, default_params(office), transform=pose)
        labels = label_segments(seg, match_truth(seg, frame.visible_points), batch, k).labels
        normal_z = np.abs(seg.scene.primitives.axes[:, 2, 2])
        tilts += np.degrees(np.arccos(np.clip(normal_z[np.isin(labels, horizontal)], 0, 1))).tolist()
    assert len(tilts) >= 5
    assert np.median(tilts) < 1.5 and max(tilts) < 5.0, sorted(tilts)
