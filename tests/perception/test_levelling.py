"""Levelling with what a real user knows (a rough up direction), organised clouds, the domain's minimum sizes and
the sensor's noise: on rendered frames moved into a camera's frame, and on the real Kinect frames when present."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kbrec.geometry import Camera
from kbrec.perception import (
    Cloud,
    default_params,
    depth_sigma,
    match_truth,
    pixel_segments,
    plot_segmentation,
    prepare,
    read_cloud,
    render_scene,
    segment,
)
from kbrec.synth import SceneGenerator

FRAMES = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "pcl-frames"


def _looking_down(tabletop, seed: int = 3, *, floor: bool = False):
    """A camera 0.6 m above the table, looking steeply down at it; the cloud in the camera's frame."""
    batch = SceneGenerator(tabletop, random_state=seed).sample(1)
    c = batch.supports.centre[0]
    cam = Camera(position=(c[0] + 0.25, c[1], c[2] + 0.6), target=(c[0], c[1], c[2]))
    frame = render_scene(batch, tabletop, cam, random_state=0, floor=floor)
    return frame, Cloud(cam.to_camera(frame.cloud.points), frame.cloud.colors, frame.cloud.truth, "down.ply"), float(c[2])


def test_a_tabletop_frame_without_a_table_keeps_what_stands_on_the_floor_flagged_off_support(tabletop) -> None:
    """No table top in view: for training data and the world model nothing of the domain is there (the error says
    why); for recognition (``keep_small``) what stands on the floor is segmented as objects and flagged, so that it
    is reported unknown instead of the frame being refused."""
    from kbrec.geometry import Primitives, Supports
    from kbrec.perception import CloudError
    from kbrec.scenes import SceneBatch

    names = tabletop.class_names
    items = [("Vase", (0.0, 0.0, 0.15), (0.15, 0.15, 0.3)), ("Bowl", (0.45, 0.1, 0.06), (0.25, 0.25, 0.12))]
    batch = SceneBatch.one_scene(scene_id="floor", class_names=names, supports=Supports.none(1),
                                 primitives=Primitives.boxes(np.array([c for _, c, _ in items]),
                                                             np.array([e for _, _, e in items])),
                                 labels=np.array([names.index(k) for k, _, _ in items]))
    cam = Camera(position=(0.2, -1.0, 0.9), target=(0.2, 0.0, 0.1))
    frame = render_scene(batch, tabletop, cam, random_state=0, floor=True)
    cloud = Cloud(cam.to_camera(frame.cloud.points), frame.cloud.colors, frame.cloud.truth, "floor.ply")
    params = default_params(tabletop, up=(0.0, -1.0, 0.0))
    with pytest.raises(CloudError, match="no table top found"):
        segment(cloud, params)
    seg = segment(cloud, params, keep_small=True)
    assert seg.off_support.all() and not seg.scene.supports.present[0]
    assert any("flagged as not on the domain's support" in n for n in seg.notes)
    p = seg.scene.primitives
    standing = p.extents[:, 0] < 1.0  # besides the floor (the coarse pass keeps no ground truth to match)
    assert standing.sum() == 2  # the vase and the bowl, each its own segment
    np.testing.assert_allclose(np.sort(p.centroid[standing, 2] + p.extents[standing, 2] / 2), [0.12, 0.3], atol=0.02)
    assert [o.get("off_support") for o in next(seg.scene_dicts())["objects"]] == [True] * seg.n_segments


def test_a_table_seen_from_above_without_a_floor_is_levelled_on_the_table(tabletop) -> None:
    frame, cloud, table_height = _looking_down(tabletop)
    assert frame.cloud.points[:, 2].min() > 0.5  # no floor in the image
    params = default_params(tabletop, up=(0.0, 0.0, -1.0))  # "the camera looks down": 22 degrees off the truth
    prepared = prepare(cloud, params, voxel_size=params.support_voxel_size)
    assert prepared.reference.kind == "support" and 15 < prepared.reference.tilt < 30
    assert "no floor in view" in prepared.notes[-1] and "rms" in prepared.notes[-1]
    seg = segment(cloud, params)
    assert abs(seg.scene.supports.centre[0, 2] - tabletop_support_height(tabletop)) < 0.02
    quality = match_truth(seg, frame.visible_points)
    found, total = quality.recovered(200)
    assert total >= 3 and found >= 0.6 * total
    # the table's true height differs from the typical one: heights above it are right, the level is the domain's
    assert abs(table_height - seg.scene.supports.centre[0, 2]) < 0.2


def tabletop_support_height(tabletop) -> float:
    return default_params(tabletop).support_height


def test_with_a_floor_in_view_the_floor_stays_the_reference(tabletop) -> None:
    frame, cloud, table_height = _looking_down(tabletop, floor=True)
    wide = Camera(position=tuple(frame.camera.position + np.array([0.9, 0.0, 0.5])), target=tuple(frame.camera.target))
    batch = SceneGenerator(tabletop, random_state=3).sample(1)
    far = render_scene(batch, tabletop, wide, random_state=0)
    assert (far.cloud.points[:, 2] < 0.05).mean() > 0.1
    params = default_params(tabletop, up=(0.0, -1.0, 0.0))
    prepared = prepare(Cloud(wide.to_camera(far.cloud.points), source="wide.ply"), params, voxel_size=params.support_voxel_size)
    assert prepared.reference.kind == "floor"
    seg = segment(Cloud(wide.to_camera(far.cloud.points), far.cloud.colors, far.cloud.truth, "wide.ply"), params)
    assert abs(seg.scene.supports.centre[0, 2] - table_height) < 0.03  # measured above the floor, not assumed


def test_a_pitched_camera_finds_its_floor_with_the_camera_frame_up(home) -> None:
    rng = np.random.default_rng(1)
    floor = np.c_[rng.uniform(0.3, 4.0, 30_000), rng.uniform(-2, 2, 30_000), rng.normal(0, 0.003, 30_000)]
    wall = np.c_[np.full(15_000, 4.0) + rng.normal(0, 0.003, 15_000), rng.uniform(-2, 2, 15_000), rng.uniform(0, 2.5, 15_000)]
    crate = np.c_[rng.uniform(1.5, 1.9, 3000), rng.uniform(-0.2, 0.2, 3000), rng.uniform(0, 0.4, 3000)]
    world = np.vstack([floor, wall, crate])
    cam = Camera(position=(0.0, 0.0, 1.4), target=(1.4, 0.0, 0.0))  # pitched 45 degrees down, 1.4 m high
    cloud = Cloud(cam.to_camera(world), None, None, "pitched.ply")
    prepared = prepare(cloud, default_params(home, up=(0.0, -1.0, 0.0)))
    assert prepared.reference.kind == "floor" and 40 < prepared.reference.tilt < 50
    np.testing.assert_allclose(prepared.sensor[2], 1.4, atol=0.02)  # the camera's height above the floor
    with pytest.raises(Exception, match="no floor plane found.*within 30 degrees"):
        prepare(cloud, default_params(home, up=(0.0, -1.0, 0.0), max_tilt=30.0))


def test_fragments_smaller_than_the_domain_and_the_sensor_allow_are_dropped(tabletop) -> None:
    params = default_params(tabletop)
    assert params.min_size == pytest.approx(0.065)  # the shipped vase: 0.10 - 0.035 m across
    assert depth_sigma(5.0) == pytest.approx(0.0012 + 0.0019 * 4.6 ** 2)
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.5, 0.5, (40_000, 2)), rng.normal(0.75, 0.001, 40_000)]
    floor = np.c_[rng.uniform(-1.5, 1.5, (40_000, 2)), rng.normal(0.0, 0.001, 40_000)]
    mug = np.c_[rng.uniform(0.0, 0.09, (3000, 2)), rng.uniform(0.755, 0.85, 3000)]
    crumbs = [np.c_[rng.uniform(0, 0.012, (60, 2)) + xy, rng.uniform(0.757, 0.768, 60)]
              for xy in ((-0.3, -0.3), (0.3, -0.2), (-0.2, 0.3))]
    points = np.vstack([table, floor, mug, *crumbs])
    seg = segment(Cloud(points, source="crumbs.ply"), params)
    assert seg.n_segments == 1 and np.max(seg.scene.primitives.extents[0]) > 0.08
    assert any("dropped 3 parts smaller than the domain's smallest object (6.5 cm)" in n for n in seg.notes)
    assert not seg.undersized.any()
    kept = segment(Cloud(points, source="crumbs.ply"), params.with_overrides(min_size=0.005))
    assert kept.n_segments == 4 and not kept.undersized.any()
    # Resolved by the sensor but smaller than anything the domain knows: kept and flagged, for recognition to call
    # unknown (never dropped silently), and written so in the scene file.
    flagged = segment(Cloud(points, source="crumbs.ply"), params, keep_small=True)
    assert flagged.n_segments == 4 and flagged.undersized.sum() == 3
    assert np.max(flagged.scene.primitives.extents[~flagged.undersized][0]) > 0.08  # the mug is not flagged
    objects = next(flagged.scene_dicts())["objects"]
    assert sum(bool(o.get("undersized")) for o in objects) == 3
    assert any("3 parts are smaller than the domain's smallest object (6.5 cm): kept" in n for n in flagged.notes)
    # What the sensor cannot resolve is noise, dropped either way.
    noisy = segment(Cloud(points, source="crumbs.ply"), params.with_overrides(depth_noise=(0.01, 0.0)), keep_small=True)
    assert noisy.n_segments == 1 and any("dropped 3 fragments smaller than three times" in n for n in noisy.notes)


def test_an_organised_cloud_keeps_its_grid_and_marks_segments_cut_by_the_border(tmp_path, home) -> None:
    rows, cols = 60, 80
    v, u = np.mgrid[0:rows, 0:cols]
    depth = np.full((rows, cols), 2.0)
    box = (v > 20) & (v < 40) & (u > 30) & (u < 50)
    edge_box = (v > 25) & (v < 45) & (u >= 70)
    depth[box] -= 0.3
    depth[edge_box] -= 0.4
    f = 120.0  # pixels 1.4-1.7 cm apart at these depths
    pts = np.stack([(u - cols / 2) / f * depth, (v - rows / 2) / f * depth, depth], axis=-1).reshape(-1, 3)
    pts[(u < 3).reshape(-1)] = np.nan  # the invalid band a Kinect leaves
    lines = ["# .PCD v0.7", "VERSION 0.7", "FIELDS x y z", "SIZE 4 4 4", "TYPE F F F", "COUNT 1 1 1",
             f"WIDTH {cols}", f"HEIGHT {rows}", "VIEWPOINT 0 0 0 1 0 0 0", f"POINTS {rows * cols}", "DATA ascii"]
    lines += [" ".join("nan" if np.isnan(x) else f"{x:.5f}" for x in p) for p in pts]
    (tmp_path / "organised.pcd").write_text("\n".join(lines) + "\n")
    cloud = read_cloud(tmp_path / "organised.pcd")
    assert cloud.grid == (rows, cols) and np.isnan(cloud.points).any(axis=1).sum() == rows * 3
    params = default_params(home, level="none", ransac_distance=0.02, voxel_size=0.01, cluster_eps=0.03,
                            min_points=10, structure_area=0.5, min_size=0.05)
    seg = segment(cloud, params)
    assert seg.n_segments == 3  # the back wall, the box, the box at the image's right edge
    cut = {i for i in range(seg.n_segments) if seg.truncated[i]}
    by_depth = np.argsort(seg.scene.primitives.centroid[:, 2])  # nearest first: the edge box, then the box
    assert by_depth[0] in cut and by_depth[1] not in cut
    labels = pixel_segments(cloud, seg).reshape(rows, cols)
    assert (labels[box] == by_depth[1]).mean() > 0.9
    png = plot_segmentation(tmp_path / "seg.png", cloud, seg)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------- the real Kinect frames (../shared/data/pcl-frames)
def _frame(name: str) -> Path:
    path = FRAMES / name
    if not path.is_file():
        pytest.skip(f"the real Kinect frames are not here ({path}); they come with ../shared/data/pcl-frames")
    return path


@pytest.mark.slow
def test_real_office_frame_finds_floor_walls_and_the_door_wall(office) -> None:
    cloud = read_cloud(_frame("office1.pcd"))
    assert cloud.grid == (480, 640)
    seg = segment(cloud, default_params(office, up=(0.0, -1.0, 0.0)))
    assert any(n.startswith("levelled on the floor") for n in seg.notes)
    p = seg.scene.primitives
    normal_z = np.abs(p.axes[:, 2, 2])
    area = p.area
    floor = (normal_z > 0.95) & (np.abs(p.centroid[:, 2]) < 0.05) & (area > 1.0)
    walls = (normal_z < 0.2) & (area > 2.0)
    assert floor.sum() == 1
    assert walls.sum() >= 3  # the door's wall 5 m away, the cabinet front, the left wall
    far = walls & (p.centroid[:, 1] > 4.5)
    assert 1 <= far.sum() <= 2, "the door's wall (and the door in it), not depth-quantised slices of it"
    assert area[far].max() > 8.0


@pytest.mark.slow
@pytest.mark.parametrize("name, objects", [("milk_cartoon_all_small_clorox.pcd", 3), ("laptop_box_floor.pcd", 2)])
def test_real_floor_frames_give_the_floor_and_their_objects(name, objects, home) -> None:
    seg = segment(read_cloud(_frame(name)), default_params(home, up=(0.0, -1.0, 0.0)))
    p = seg.scene.primitives
    floor = (p.extents[:, 2] < 0.15) & (p.extents[:, 0] > 1.0)
    assert floor.sum() == 1
    in_view = ~floor & ~seg.truncated
    assert abs(int(in_view.sum()) - objects) <= 1


@pytest.fixture(scope="module")
def shipped_crfs():
    """A CRF per shipped domain, trained on 300 of its synthetic scenes."""
    from kbrec import load_domain
    from kbrec.features import FeatureExtractor
    from kbrec.recognizers import CRFRecognizer
    from kbrec.synth import generate_scenes

    out = {}
    for name in ("office", "home", "tabletop"):
        domain = load_domain(name)
        train = FeatureExtractor(domain).transform(generate_scenes(domain, 300, random_state=0))
        out[name] = (domain, CRFRecognizer(random_state=0).fit(train))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name, objects", [("milk_cartoon_all_small_clorox.pcd", 3), ("laptop_box_floor.pcd", 2)])
@pytest.mark.parametrize("domain_name", ["office", "home", "tabletop"])
def test_real_floor_frames_objects_are_unknown_to_every_shipped_domain(name, objects, domain_name, shipped_crfs) -> None:
    """The household objects on the carpet, and the laptop and the box: the floor and the objects (within one), and
    every object unknown: smaller than any office object, unlike every home class, and, with no table top in view,
    not on the tabletop domain's support."""
    from kbrec._pipeline import recognize_cloud

    domain, crf = shipped_crfs[domain_name]
    result = recognize_cloud(read_cloud(_frame(name)), domain, crf, params=default_params(domain, up=(0.0, -1.0, 0.0)))
    seg = result.segmentation
    p = seg.scene.primitives
    floor = (p.extents[:, 2] < 0.15) & (p.extents[:, 0] > 1.0) & (np.abs(p.centroid[:, 2]) < 0.05)
    assert floor.any()  # (the office's planar patches cut the carpet of the laptop's frame in two)
    in_view = ~floor & ~seg.truncated
    assert abs(int(in_view.sum()) - objects) <= 1
    assert (result.scene.labels[in_view] == -1).all()
    if domain_name == "tabletop":
        assert seg.off_support.all() and (result.scene.labels == -1).all()


@pytest.mark.slow
def test_real_objects_smaller_than_every_class_of_the_domain_are_unknown(office) -> None:
    """The three household objects on the carpet are smaller than anything an office holds (its smallest object is
    about 28 cm across): recognition keeps them and calls them unknown, instead of dropping them as fragments."""
    from kbrec._pipeline import recognize_cloud
    from kbrec.features import FeatureExtractor
    from kbrec.recognizers import CRFRecognizer
    from kbrec.synth import generate_scenes

    crf = CRFRecognizer(random_state=0).fit(FeatureExtractor(office).transform(generate_scenes(office, 300, random_state=0)))
    cloud = read_cloud(_frame("milk_cartoon_all_small_clorox.pcd"))
    params = default_params(office, up=(0.0, -1.0, 0.0))
    assert segment(cloud, params).n_segments == 1  # for training data and the world model: only the floor
    result = recognize_cloud(cloud, office, crf, params=params)
    seg = result.segmentation
    in_view = seg.undersized & ~seg.truncated
    assert abs(int(in_view.sum()) - 3) <= 1
    assert (result.scene.labels[seg.undersized] == -1).all()
    assert result.scene.labels[~seg.undersized].tolist() == [office.class_names.index("Floor")]
    assert any("smaller than the domain's smallest object" in n for n in result.notes)
    kept = recognize_cloud(cloud, office, crf, params=params, reject=False)
    assert (kept.scene.labels >= 0).all()  # without the reject option every segment gets its best class
