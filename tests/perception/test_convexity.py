"""The objects mode's clusters: split at concave creases (``split_concave``, kbrec:splitConcaveParts), and not cut
by horizontal slices through vertical surfaces taken for supports; on frames ray-cast from boxes placed by hand,
in the camera's frame with its pose as a sensor gives them, and on the real Kinect frame of a laptop beside a box
when present."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kbrec.geometry import Camera, Primitives
from kbrec.perception import Cloud, default_params, depth_sigma, match_truth, read_cloud, render_scene, segment
from kbrec.perception._convexity import patch_size
from kbrec.scenes import SceneBatch

FRAMES = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "pcl-frames"
CAMERA = Camera(position=(0.0, -0.85, 0.75), target=(0.0, -0.05, 0.05))


def _frame(home, boxes: list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]):
    """A home scene of a floor and ``boxes`` (class, centre, extents; axis-aligned), ray-cast from ``CAMERA``:
    the rendered frame and the cloud in the camera's frame with its camera-to-world transform."""
    floor = [("Floor", (0.0, 0.0, -0.01), (4.0, 4.0, 0.02))]
    items = floor + boxes
    names = home.class_names
    prims = Primitives.boxes(np.array([c for _, c, _ in items]), np.array([e for _, _, e in items]))
    batch = SceneBatch.one_scene(scene_id="hand", primitives=prims, class_names=names,
                                 labels=np.array([names.index(k) for k, _, _ in items]))
    frame = render_scene(batch, home, CAMERA, random_state=0)
    cloud = Cloud(CAMERA.to_camera(frame.cloud.points), frame.cloud.colors, frame.cloud.truth, "hand.ply")
    return frame, cloud, np.linalg.inv(CAMERA.extrinsics())


def _segment(home, boxes, **overrides):
    frame, cloud, transform = _frame(home, boxes)
    seg = segment(cloud, default_params(home, **overrides), transform=transform, keep_small=True)
    return frame, seg, match_truth(seg, frame.visible_points)


# A flat box lying 3.5 cm from an upright one on the floor: closer than the home domain's cluster distance (5 cm).
BESIDE = [("Cabinet", (0.0, 0.0, 0.15), (0.38, 0.11, 0.3)), ("Cushion", (0.0, -0.19, 0.05), (0.3, 0.2, 0.1))]


def _purity(seg, frame) -> list[float]:
    """Per segment, the share of its points from its most common true object."""
    truth = seg.cloud.truth
    return [float(np.bincount(truth[seg.segment_of == i] + 1).max() / (seg.segment_of == i).sum())
            for i in range(seg.n_segments)]


def test_two_objects_closer_than_the_cluster_distance_come_apart_at_the_concave_crease(home) -> None:
    assert home.split_concave_parts and default_params(home).split_concave  # the home ontology turns it on
    frame, merged, q = _segment(home, BESIDE, split_concave=False)
    assert q.best_iou[1:].min() < 0.5 and min(_purity(merged, frame)) < 0.7  # one cluster holds both
    frame, seg, q = _segment(home, BESIDE)
    assert (q.best_iou[1:] > 0.85).all(), q.best_iou
    assert seg.n_segments == merged.n_segments + 1
    assert sorted(q.segment_object.tolist()) == [0, 1, 2]


def test_convex_objects_are_not_split(home) -> None:
    """A box seen on three faces and a cylinder (convex, curved): the same segments with and without splitting."""
    boxes = [("Cabinet", (0.0, 0.0, 0.2), (0.5, 0.3, 0.4)), ("Bottle", (0.5, -0.2, 0.15), (0.12, 0.12, 0.3))]
    _, whole, _ = _segment(home, boxes, split_concave=False)
    _, seg, q = _segment(home, boxes)
    assert seg.n_segments == len(boxes) + 1  # and the floor
    np.testing.assert_array_equal(seg.segment_of, whole.segment_of)
    assert (q.segment_object == [0, 1, 2]).all()


CORNER = [("Shelf", (0.0, 0.2, 0.3), (0.6, 0.05, 0.6)), ("Shelf", (-0.275, -0.075, 0.3), (0.05, 0.5, 0.6))]


def test_a_single_object_of_concave_parts_is_split_by_design(home) -> None:
    """Two panels of a corner shelf, touching, their inner corner towards the camera: one object, but its parts
    meet at a concave crease, so they are split (why a domain states kbrec:splitConcaveParts rather than kbrec
    doing it everywhere); without the setting the two panels share a segment."""
    frame, whole, _ = _segment(home, CORNER, split_concave=False)
    assert min(_purity(whole, frame)) < 0.7
    frame, seg, q = _segment(home, CORNER)
    assert min(_purity(seg, frame)) > 0.9
    assert sorted(q.segment_object.tolist()) == [0, 1, 2]


def test_a_horizontal_slice_through_vertical_surfaces_is_no_support(home) -> None:
    """RANSAC's plane band also fits a horizontal slice through the two panels, and the slice's outline (the L's
    hull) is as large as a small table's top; but it stands in columns of voxels as deep as the band, where a
    surface stands one voxel deep, so it is no support and does not cut the panels at its height."""
    frame, seg, _ = _segment(home, CORNER, split_concave=False)
    assert seg.n_segments == 2  # the floor and the two panels as one (they touch)
    truth = seg.cloud.truth
    panels = seg.segment_of == 1
    assert (truth[panels] >= 1).mean() > 0.99 and panels[truth >= 1].mean() > 0.85  # less their feet, in the floor band


def test_the_patch_size_follows_the_sensor_noise() -> None:
    near = patch_size(float(depth_sigma(0.8)), 0.02, 10.0, 0.05)
    far = patch_size(float(depth_sigma(4.0)), 0.02, 10.0, 0.05)
    assert 0.05 <= near < 0.06  # about the cluster distance near the sensor
    assert far > 2 * near  # far away the depth noise needs larger patches for a normal to hold
    assert patch_size(0.0, 0.02, 10.0, 0.01) == pytest.approx(0.04)  # at least two voxels


def test_the_setting_is_the_domains_and_the_objects_modes(home, office, tabletop) -> None:
    assert not office.split_concave_parts and not tabletop.split_concave_parts
    assert not default_params(office).split_concave and not default_params(tabletop).split_concave
    assert not default_params(home, split_concave=False).split_concave
    with pytest.raises(ValueError, match="'split_concave'.*True or False"):
        default_params(home, split_concave="yes")
    with pytest.raises(ValueError, match="'concave_tolerance'.*degrees"):
        default_params(home, concave_tolerance=0)


@pytest.mark.slow
def test_real_laptop_beside_a_box_are_two_objects_unknown_to_the_home_crf(home) -> None:
    """The real Kinect frame: the laptop and the box (2.8 cm apart at full resolution, corner to corner on the 2 cm
    grid) were one box, which the home CRF called Floor; split, they are two, and both unknown to it."""
    from kbrec._pipeline import recognize_cloud
    from kbrec.features import FeatureExtractor
    from kbrec.recognizers import CRFRecognizer
    from kbrec.synth import generate_scenes

    path = FRAMES / "laptop_box_floor.pcd"
    if not path.is_file():
        pytest.skip(f"the real Kinect frames are not here ({path}); they come with ../shared/data/pcl-frames")
    cloud = read_cloud(path)
    params = default_params(home, up=(0.0, -1.0, 0.0))
    whole = segment(cloud, params.with_overrides(split_concave=False))
    seg = segment(cloud, params)
    floor = seg.scene.primitives.extents[:, 0] > 1.0
    in_view = ~floor & ~seg.truncated
    assert int(in_view.sum()) == 2
    assert int((~whole.truncated).sum()) == 1  # one box holding both (the floor is cut by the border)
    extents = np.sort(seg.scene.primitives.extents[in_view], axis=1)
    assert (extents[:, -1] < 0.45).all()  # each a box or a laptop, not the two (0.57 m)
    crf = CRFRecognizer(random_state=0).fit(FeatureExtractor(home).transform(generate_scenes(home, 300, random_state=0)))
    result = recognize_cloud(cloud, home, crf, params=params)
    assert (result.scene.labels[in_view] == -1).all()


# ---------------------------------------------------------------- convex_parts on point sets built here
VOXEL = 0.02
ABOVE = np.array([0.0, 0.2, 1.0])  # the sensor, 1 m above the surfaces


def _valley(angle: float, *, shift: float = 0.0, noise: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two planes on a 2 cm grid meeting along the y axis in a valley of ``angle`` degrees (each rising away from it
    by half), seen from above: points and which plane each is on. ``shift`` moves the crease against the grid."""
    half = np.radians(angle / 2)
    u, w = np.meshgrid(np.arange(0.0, 0.3, VOXEL), np.arange(0.0, 0.4, VOXEL), indexing="ij")
    u, w = u.ravel(), w.ravel()
    left = np.stack([-u * np.cos(half), w, u * np.sin(half)], axis=1)
    right = np.stack([u * np.cos(half), w, u * np.sin(half)], axis=1)[u > 0]
    points = np.concatenate([left, right])
    points[:, 0] += shift
    points[:, 2] += np.random.default_rng(seed).normal(0.0, noise, len(points)) if noise else 0.0
    return points, np.r_[np.zeros(len(left)), np.ones(len(right))]


def _parts(points: np.ndarray, patch: float = 0.05) -> np.ndarray:
    from kbrec.perception._convexity import convex_parts

    return convex_parts(points, ABOVE, patch=patch, voxel=VOXEL, tolerance=10.0, min_size=0.1, min_points=20)


@pytest.mark.parametrize("angle", [30, 40, 60, 90])
@pytest.mark.parametrize("shift", [0.0, 0.013, 0.027, 0.04])
def test_a_valley_is_cut_along_its_crease_wherever_the_grid_falls(angle, shift) -> None:
    """Two parts, each holding its own plane: the patches straddling the crease, whose normals lie between the two
    planes', make a strip along it, which is narrower than a patch and merged into one side."""
    points, side = _valley(angle, shift=shift)
    labels = _parts(points)
    assert labels.max() == 1
    away = np.abs(points[:, 0] - shift) > 0.05  # more than a patch from the crease
    assert len(np.unique(labels[away] * 2 + side[away])) == 2  # each part all of one plane there


def test_a_valley_shallower_than_the_tolerance_is_one_surface() -> None:
    for shift in (0.0, 0.013, 0.027):
        assert _parts(_valley(5, shift=shift)[0]).max() == 0


def test_a_noisy_surface_cut_by_its_noise_is_mended_by_the_planes_on_both_sides_of_each_cut() -> None:
    """Patches too small for the depth noise (1 cm on a flat surface, 4 cm patches) give many concave links; the
    cuts between the parts they leave are not significant once planes are fitted on both sides of each: one part."""
    points, _ = _valley(0, noise=0.01)
    assert _parts(points, patch=0.04).max() == 0


def test_surfaces_meeting_only_along_the_line_between_them_are_a_singular_connection() -> None:
    """The paper's sanity criterion: a connection that looks convex but whose centroids lie nearly along the edge in
    which the two planes would meet (surfaces touching in a point, not along an edge) is not one surface."""
    from kbrec.perception._convexity import _convex_links

    normals = np.array([[0.0, 0.34, 0.94], [0.0, -0.34, 0.94]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    links = np.array([[0, 1]])
    along_edge = np.array([[0.0, 0.0, 0.0], [-0.05, -0.0025, 0.0]])  # (n_i - n_j) . d > 0, d nearly along x
    across = np.array([[0.0, 0.0, 0.0], [0.0, -0.05, -0.01]])  # a ridge: convex, d across the edge
    assert not _convex_links(along_edge, normals, links, 10.0)[0]
    assert _convex_links(across, normals, links, 10.0)[0]
