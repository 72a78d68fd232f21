"""Known boxes and patches give known derived quantities, including the edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec.geometry import (
    Primitives,
    border_distance,
    border_frame,
    bounding_box_area,
    box_gap,
    elongation,
    horizontal_extents,
    is_on,
    is_under,
    orientation_deg,
    rectangle_polygon,
    rotation_z,
    tilted_frames,
    vertical_extent,
    volume,
)

I0, I1 = np.array([0]), np.array([1])


def test_patch_orientation_horizontal_vertical_tilted() -> None:
    frames = tilted_frames(np.zeros(3), np.array([0.0, 90.0, 30.0]))
    p = Primitives.patches(np.zeros((3, 3)), frames, np.array([[2.0, 1.0]] * 3))
    assert orientation_deg(p) == pytest.approx([0.0, 90.0, 30.0])
    assert vertical_extent(p) == pytest.approx([0.0, 1.0, 0.5])  # the 1 m side rises with the tilt
    assert bounding_box_area(p) == pytest.approx([2.0, 2.0, 2.0])
    assert elongation(p) == pytest.approx([2.0, 2.0, 2.0])
    assert np.allclose(np.linalg.det(frames), 1.0)


def test_polygon_area_replaces_rectangle_area_for_patches() -> None:
    p = Primitives.patches(np.zeros((1, 3)), np.eye(3)[None], np.array([[2.0, 1.0]]), area=np.array([1.5]))
    assert bounding_box_area(p) == pytest.approx([1.5])


def test_box_volume_and_horizontal_extents_follow_the_vertical_axis() -> None:
    upright = Primitives.boxes(np.zeros((1, 3)), np.array([[0.3, 0.2, 0.1]]), rotation_z(np.array([0.7])))
    length, width, height = horizontal_extents(upright)
    assert (length[0], width[0], height[0]) == pytest.approx((0.3, 0.2, 0.1))
    lying = np.array([[[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]])  # local y now points up
    box = Primitives.boxes(np.zeros((1, 3)), np.array([[0.3, 0.2, 0.1]]), lying)
    length, width, height = horizontal_extents(box)
    assert (length[0], width[0], height[0]) == pytest.approx((0.3, 0.1, 0.2))
    assert volume(box) == pytest.approx([0.006])
    assert orientation_deg(box) == pytest.approx([90.0])  # its largest face (0.3 x 0.2) now stands upright


def test_box_gap_separated_touching_overlapping_rotated() -> None:
    cube = np.ones((2, 3))
    far = Primitives.boxes(np.array([[0.0, 0, 0], [3.0, 0, 0]]), cube)
    assert box_gap(far, I0, I1) == pytest.approx([2.0])
    touching = Primitives.boxes(np.array([[0.0, 0, 0], [1.0, 0, 0]]), cube)
    assert box_gap(touching, I0, I1) == pytest.approx([0.0])
    overlapping = Primitives.boxes(np.array([[0.0, 0, 0], [0.4, 0.2, 0]]), cube)
    assert box_gap(overlapping, I0, I1) == pytest.approx([0.0])
    rotated = Primitives.boxes(np.array([[0.0, 0, 0], [3.0, 0, 0]]), cube, np.stack([np.eye(3), rotation_z(np.array(np.pi / 4))]))
    assert box_gap(rotated, I0, I1) == pytest.approx([3.0 - 0.5 - np.sqrt(2) / 2])
    stacked_patches = Primitives.patches(np.array([[0.0, 0, 0.0], [0.0, 0, 0.7]]), np.stack([np.eye(3)] * 2), np.ones((2, 2)))
    assert box_gap(stacked_patches, I0, I1) == pytest.approx([0.7])


def test_on_and_under() -> None:
    table = [0.0, 0.0, 0.70]
    p = Primitives.boxes(np.array([table, [0.1, 0.1, 0.80], [0.1, 0.1, 1.0], [2.0, 0.0, 0.80], [0.0, 0.0, 0.35]]),
                         np.array([[1.0, 0.6, 0.04], [0.1, 0.1, 0.16], [0.1, 0.1, 0.16], [0.1, 0.1, 0.16], [0.8, 0.5, 0.66]]))
    on = is_on(p, np.array([1, 2, 3]), np.array([0, 0, 0]), tolerance=0.02)
    assert on.tolist() == [True, False, False]  # resting / lifted 20 cm / beside the table
    assert is_under(p, np.array([4]), np.array([0]), tolerance=0.02).tolist() == [True]


def test_support_border_and_centre_distances() -> None:
    poly = rectangle_polygon(np.zeros((3, 2)), np.full(3, 2.0), np.full(3, 1.0), np.zeros(3))
    d = border_distance(np.array([[0.0, 0.0], [0.9, 0.0], [1.5, 0.0]]), poly)
    assert d == pytest.approx([0.5, 0.1, -0.5])
    forward, left = border_frame(np.array([[0.0, 0.45], [0.95, 0.0], [0.0, -0.45]]), poly)
    assert forward == pytest.approx(np.array([[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0]]))
    assert left == pytest.approx(np.array([[1.0, 0.0], [0.0, -1.0], [-1.0, 0.0]]))
