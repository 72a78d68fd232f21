"""The hot kernels of segmentation against the plain computations they replace: the table polygon's point test on
a grid of cells, the plane fit from the scatter matrix, the image components bridged across gaps, the convex hull
after the octagon filter; and the allocator setting a replay asks for."""

from __future__ import annotations

import platform
import subprocess
import sys

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, cKDTree

from kbrec.perception import retain_freed_memory
from kbrec.perception._organised import image_clusters
from kbrec.perception._prepare import fit_plane
from kbrec.perception._segment import _hull, _inside


def _edge_by_edge(x: np.ndarray, y: np.ndarray, polygon: np.ndarray, margin: float) -> np.ndarray:
    edge = np.roll(polygon, -1, axis=0) - polygon
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.linalg.norm(edge, axis=1, keepdims=True)
    return ((x[:, None] - polygon[:, 0]) * normal[:, 0] + (y[:, None] - polygon[:, 1]) * normal[:, 1] <= margin).all(axis=1)


@pytest.mark.parametrize("margin", [0.0, 0.015, 0.4])
def test_polygon_test_on_cells_agrees_with_every_edge(margin: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(10):
        corners = rng.normal(size=(60, 2)) * rng.uniform(0.2, 1.5, 2) + rng.uniform(-3, 3, 2)
        polygon = corners[ConvexHull(corners).vertices]  # counter-clockwise
        xy = corners.mean(axis=0) + rng.uniform(-4, 4, (80_000, 2))  # enough points for the grid of cells
        inside = _inside(xy[:, 0], xy[:, 1], polygon, margin)
        assert 0 < inside.sum() < len(xy)
        np.testing.assert_array_equal(inside, _edge_by_edge(xy[:, 0], xy[:, 1], polygon, margin))


def test_plane_from_the_scatter_matrix_is_the_least_squares_plane() -> None:
    rng = np.random.default_rng(3)
    for distance in (0.5, 5.0, 50.0, 1e5, 5e6):  # far from the origin: the sums cancel the most (map coordinates)
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        a = np.cross(normal, [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(normal, a)
        uv = rng.uniform(-0.5, 0.5, (20_000, 2))
        points = distance * normal + uv[:, :1] * a + uv[:, 1:] * b + rng.normal(0, 0.002, (20_000, 1)) * normal
        n, d = fit_plane(points)
        _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
        sign = np.sign(n @ vt[2])
        np.testing.assert_allclose(n, sign * vt[2], atol=1e-9)
        np.testing.assert_allclose(d, -sign * vt[2] @ points.mean(axis=0), atol=1e-9)
        assert abs(abs(n @ normal) - 1) < 1e-4


def test_bridged_components_are_the_components_of_every_pair() -> None:
    """The image's components joined by border pairs across components are the components of all the pairs."""
    rng = np.random.default_rng(5)
    width = 120
    pixel = np.sort(rng.choice(80 * width, 4000, replace=False))
    rows, cols = np.divmod(pixel, width)
    depth = 1.0 + 0.02 * (cols // 30) + rng.normal(0, 0.001, len(pixel))  # four slabs, 2 cm apart in depth
    points = np.stack([cols * 0.002, rows * 0.002, depth], axis=1)
    eps = 0.015
    labels = image_clusters(points, pixel, width, eps=eps)
    image = np.full(80 * width, -1)
    image[pixel] = np.arange(len(pixel))
    grid = image.reshape(80, width)
    pairs = [np.stack([a[(a >= 0) & (b >= 0)], b[(a >= 0) & (b >= 0)]], axis=1)
             for a, b in ((grid[:, :-1], grid[:, 1:]), (grid[:-1], grid[1:]))]
    pairs = np.concatenate(pairs)
    gap = points[pairs[:, 0]] - points[pairs[:, 1]]
    pairs = pairs[np.einsum("ij,ij->i", gap, gap) < eps * eps]
    border = np.flatnonzero(np.bincount(pairs.ravel(), minlength=len(pixel)) < 4)
    near = border[cKDTree(points[border]).query_pairs(eps, output_type="ndarray")]
    every = np.concatenate([pairs, near])
    graph = coo_matrix((np.ones(len(every)), (every[:, 0], every[:, 1])), shape=(len(pixel),) * 2)
    expected = connected_components(graph, directed=False)[1]
    assert labels.max() > 0
    np.testing.assert_array_equal(labels, expected)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's; elsewhere the call is a no-op")
def test_freed_memory_is_retained_with_glibc() -> None:
    """In a process of its own: the setting holds for the whole process."""
    code = "from kbrec.perception import retain_freed_memory as r; raise SystemExit(0 if r() is True else 1)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


@pytest.mark.parametrize("keep", [-1, 2**31, 4 << 30])
def test_freed_memory_setting_refuses_what_a_c_int_cannot_hold(keep: int) -> None:
    with pytest.raises(ValueError, match="between 0 and"):
        retain_freed_memory(keep)


def test_polygon_test_on_cells_gives_false_for_a_nan_point() -> None:
    rng = np.random.default_rng(2)
    xy = rng.uniform(-1, 1, (70_000, 2))
    xy[5] = np.nan
    square = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    inside = _inside(xy[:, 0], xy[:, 1], square, 0.0)
    assert not inside[5]
    np.testing.assert_array_equal(np.delete(inside, 5), np.delete(_edge_by_edge(xy[:, 0], xy[:, 1], square, 0.0), 5))


@pytest.mark.parametrize("kind", ["normal", "uniform", "grid with repeats", "thin", "far from the origin"])
def test_convex_hull_after_the_octagon_filter_is_qhulls(kind: str) -> None:
    rng = np.random.default_rng(3)
    for n in (5, 900, 1500, 4000, 20_000):
        xy = {"normal": lambda: rng.normal(size=(n, 2)),
              "uniform": lambda: rng.uniform(size=(n, 2)),
              "grid with repeats": lambda: np.round(rng.uniform(size=(n, 2)) * 20) / 20,  # collinear, duplicated
              "thin": lambda: rng.uniform(size=(n, 2)) * [1.0, 1e-3],
              "far from the origin": lambda: rng.normal(size=(n, 2)) * 0.05 + [3.2, -1.7]}[kind]()
        vertices = _hull(xy)
        expected = xy[ConvexHull(xy).vertices]
        assert sorted(map(tuple, xy[vertices])) == sorted(map(tuple, expected))  # the same corners (repeats: any)
        corner = xy[vertices]
        a, b = np.roll(corner, -1, axis=0) - corner, np.roll(corner, -2, axis=0) - corner
        turn = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        assert (turn > 0).all()  # counter-clockwise, as qhull gives them
