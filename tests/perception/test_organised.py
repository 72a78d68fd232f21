"""Clustering an organised cloud along its image grid: what it joins and splits, and that a rendered table frame
given as a depth camera delivers it (a point per pixel, NaN holes) is segmented as its unorganised points are."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec.perception import Cloud, default_params, prepare, segment
from kbrec.perception._organised import _image_edges, image_clusters, voxel_by_label

WIDTH = 40
STEP = 0.002  # metres between neighbouring pixels: a table object seen from about a metre


def _patch(rows: range, cols: range, depth: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points of a fronto-parallel patch of the image (x right, y down, z = depth) and their pixels."""
    r, c = np.meshgrid(np.asarray(rows), np.asarray(cols), indexing="ij")
    r, c = r.ravel(), c.ravel()
    z = np.broadcast_to(np.asarray(depth, float), r.shape) if np.ndim(depth) == 0 else np.asarray(depth, float)
    return np.stack([c * STEP, r * STEP, z], axis=1), r * WIDTH + c


def _join(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([p for p, _ in parts]), np.concatenate([q for _, q in parts])


def test_image_neighbours_at_a_depth_jump_are_apart() -> None:
    points, pixel = _join(_patch(range(10), range(0, 10), 1.0), _patch(range(10), range(10, 20), 1.05))
    labels = image_clusters(points, pixel, WIDTH, eps=0.015)
    assert len(np.unique(labels)) == 2
    assert len(np.unique(labels[:100])) == 1 and len(np.unique(labels[100:])) == 1


def test_a_hole_narrower_than_the_cluster_distance_is_bridged_a_wider_one_is_not() -> None:
    # Columns 10-13 are holes (no return): 10 mm from one side to the other; then columns 10-21, 26 mm.
    narrow = _join(_patch(range(10), range(0, 10), 1.0), _patch(range(10), range(14, 24), 1.0))
    assert len(np.unique(image_clusters(*narrow, WIDTH, eps=0.015))) == 1
    wide = _join(_patch(range(10), range(0, 10), 1.0), _patch(range(10), range(22, 32), 1.0))
    assert len(np.unique(image_clusters(*wide, WIDTH, eps=0.015))) == 2


def test_touching_surfaces_of_different_hue_come_apart_grey_ones_do_not() -> None:
    points, pixel = _join(_patch(range(10), range(0, 10), 1.0), _patch(range(10), range(10, 20), 1.0))
    red, blue, grey = np.array([0.8, 0.1, 0.1]), np.array([0.1, 0.1, 0.8]), np.array([0.5, 0.5, 0.5])
    colours = np.repeat([red, blue], 100, axis=0)
    assert len(np.unique(image_clusters(points, pixel, WIDTH, eps=0.015, colors=colours, color_threshold=0.06))) == 2
    assert len(np.unique(image_clusters(points, pixel, WIDTH, eps=0.015, colors=colours))) == 1  # no threshold
    colours[100:] = grey
    assert len(np.unique(image_clusters(points, pixel, WIDTH, eps=0.015, colors=colours, color_threshold=0.06))) == 1


def test_voxels_are_averaged_within_a_cluster_never_across_two() -> None:
    points = np.array([[0.001, 0.001, 0.001], [0.003, 0.003, 0.003], [0.002, 0.002, 0.002], [0.05, 0.0, 0.0]])
    cloud = Cloud(points, np.tile([0.2, 0.4, 0.6], (4, 1)), np.array([7, 8, 9, 10]))
    down, labels = voxel_by_label(cloud, np.array([0, 0, 1, 0]), 0.004)
    assert len(down) == 3 and sorted(labels.tolist()) == [0, 0, 1]
    joined = down.points[(labels == 0) & (down.points[:, 0] < 0.01)]
    np.testing.assert_allclose(joined, [[0.002, 0.002, 0.002]])
    assert set(down.truth.tolist()) == {7, 9, 10}  # a voxel's first point's truth


def test_prepare_says_which_pixel_each_point_came_from(table_frames, tabletop) -> None:
    frame = table_frames[0]
    organised = frame.organised()
    prepared = prepare(organised, default_params(tabletop), transform=np.eye(4))
    assert prepared.width == frame.camera.width
    np.testing.assert_array_equal(np.sort(prepared.pixel), np.sort(frame.pixel))
    np.testing.assert_allclose(prepared.raw.points, organised.points[prepared.pixel])
    turn = np.eye(4)  # the full-resolution points stay in input coordinates; levelled() takes them to the world
    turn[:3, :3], turn[:3, 3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [0.5, -0.2, 0.1]
    turned = prepare(organised, default_params(tabletop), transform=turn)
    np.testing.assert_allclose(turned.raw.points, prepared.raw.points)
    some = np.arange(0, len(turned.raw), 97)
    np.testing.assert_allclose(turned.levelled(some).points, prepared.raw.points[some] @ turn[:3, :3].T + turn[:3, 3])
    n, d = np.array([0.0, 0.6, 0.8]), -0.3  # a world plane, carried over to the input coordinates
    raw_n, raw_d = turned.raw_plane(n, d)
    np.testing.assert_allclose(turned.raw.points[some] @ raw_n + raw_d, turned.levelled(some).points @ n + d, atol=1e-12)
    with pytest.warns(UserWarning, match="thinned"):  # and through thinning a cloud too large
        thinned = prepare(organised, default_params(tabletop, max_points=50_000), transform=np.eye(4))
    assert len(thinned.pixel) == 50_000
    np.testing.assert_allclose(thinned.raw.points, organised.points[thinned.pixel])
    np.testing.assert_allclose(thinned.raw.colors, organised.colors[thinned.pixel])


def _objects(seg) -> list[int]:
    """The scene object most of each segment's points belong to (-1: the table or floor)."""
    return [int(np.bincount(seg.cloud.truth[seg.segment_of == k] + 1).argmax()) - 1 for k in range(seg.n_segments)]


@pytest.mark.parametrize("frame", range(4))
def test_a_table_frame_segments_as_well_organised_as_not(table_frames, tabletop, frame) -> None:
    """Given as a depth camera delivers it (a point per pixel, NaN holes, clustered along the image), a table frame
    gives every object that its valid points alone give (clustered with a k-d tree), in no more pieces."""
    view = table_frames[frame]
    params = default_params(tabletop)
    flat = _objects(segment(view.cloud, params, transform=np.eye(4)))
    grid = _objects(segment(view.organised(), params, transform=np.eye(4)))
    assert set(flat) - {-1} <= set(grid)
    assert len(grid) <= len(flat) + 1
    assert max(np.bincount(np.array(grid) + 1)[1:]) <= max(np.bincount(np.array(flat) + 1)[1:])


def test_the_last_pixel_of_a_row_is_no_image_neighbour_of_the_first_of_the_next() -> None:
    """Pixels are neighbours within a row and within a column only (a row's end and the next row's start are
    consecutive indices, and far apart in the image)."""
    pairs = _image_edges(np.array([WIDTH - 2, WIDTH - 1, WIDTH, 2 * WIDTH - 1]), WIDTH)
    assert sorted(map(tuple, pairs.tolist())) == [(0, 1), (1, 3)]  # the row's last two; the last column's two
