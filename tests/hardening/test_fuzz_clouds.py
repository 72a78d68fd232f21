"""Fuzzing the point-cloud path: ``read_cloud``, ``prepare`` and ``segment`` give a result or a CloudError that names
the cloud; never another exception. Files are PLY (binary and ASCII), PCD (binary, ASCII, compressed) and XYZ."""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from hypothesis import event, example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from kbrec.perception import Cloud, CloudError, Segmentation, default_params, prepare, read_cloud, segment, write_cloud
from tests.hardening.conftest import fuzz, mutated_bytes

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

PARAMS = {mode: default_params(mode=mode) for mode in ("patches", "objects", "tabletop")}


def table_scene(rng: np.random.Generator, n: int = 1500) -> np.ndarray:
    """A floor, a table top 0.75 m up and a box standing on it: enough structure for every mode to find something."""
    floor = np.c_[rng.uniform(-1.5, 1.5, (n, 2)), rng.normal(0, 0.002, n)]
    top = np.c_[rng.uniform(-0.6, 0.6, (n // 2, 1)), rng.uniform(-0.4, 0.4, (n // 2, 1)), 0.75 + rng.normal(0, 0.001, n // 2)]
    box = rng.uniform([0.0, 0.0, 0.75], [0.08, 0.08, 0.85], (n // 5, 3))
    return np.concatenate([floor, top, box])


# ---------------------------------------------------------------- arrays
nasty = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, 1e9])


@st.composite
def clouds(draw: st.DrawFn) -> Cloud:
    kind = draw(st.sampled_from(["scene", "scene", "scaled scene", "random", "constant", "line"]))
    if kind.endswith("scene"):
        pts = table_scene(np.random.default_rng(draw(st.integers(0, 3))), draw(st.sampled_from([60, 1500, 1500])))
        if kind == "scaled scene":
            pts = pts * draw(st.sampled_from([1000.0, 1e-3, 1.0])) + draw(st.sampled_from([0.0, 1e6, 1e12]))
    elif kind == "random":
        pts = draw(hnp.arrays(np.float64, (draw(st.integers(0, 300)), 3), elements=st.floats(-3, 3) | nasty))
    elif kind == "constant":
        pts = np.full((draw(st.integers(1, 500)), 3), draw(st.floats(-5, 5) | nasty))
    else:
        t = np.linspace(0, 3, draw(st.integers(2, 800)))
        pts = np.c_[t, t * 0.5, np.zeros_like(t)]
    pts = pts.copy()
    if len(pts) and draw(st.booleans()):  # sprinkle invalid returns in
        rows = draw(st.lists(st.integers(0, len(pts) - 1), max_size=20))
        pts[rows, draw(st.integers(0, 2))] = draw(nasty)
    colors = None
    if draw(st.booleans()):
        colors = draw(hnp.arrays(np.float64, (len(pts), 3), elements=st.floats(0, 1) | st.just(np.nan)))
    truth = draw(st.none() | st.just(np.arange(len(pts)) % 4 - 1))
    return Cloud(pts, colors, truth, "<fuzzed cloud>")


def check_segmentation(seg: Segmentation) -> None:
    p = seg.scene.primitives
    assert np.isfinite(p.centroid).all() and np.isfinite(p.axes).all() and np.isfinite(p.extents).all()
    assert np.allclose(np.einsum("nji,njk->nik", p.axes, p.axes), np.eye(3), atol=1e-6)
    assert len(seg.segment_of) == len(seg.cloud.points)
    assert seg.segment_of.min(initial=-1) >= -1 and seg.segment_of.max(initial=-1) < seg.n_segments


@fuzz(120)
@given(cloud=clouds(), mode=st.sampled_from(sorted(PARAMS)), level=st.sampled_from(["floor", "none", "transform"]))
@example(cloud=Cloud(np.zeros((0, 3)), source="<empty>"), mode="objects", level="floor")
@example(cloud=Cloud(np.ones((1, 3)), source="<one point>"), mode="patches", level="none")
@example(cloud=Cloud(np.full((500, 3), 0.3), source="<identical points>"), mode="tabletop", level="floor")
@example(cloud=Cloud(np.full((100, 3), np.nan), source="<all NaN>"), mode="objects", level="none")
@example(cloud=Cloud(table_scene(np.random.default_rng(0)) + 1e300, source="<huge>"), mode="objects", level="none")
@example(cloud=Cloud(np.random.default_rng(0).random((100, 3)), np.ones((50, 3)), source="<colours of 50 points>"), mode="patches",
         level="none")  # raised a broadcasting ValueError
@example(cloud=Cloud(np.array([["a", "b", "c"]] * 10), source="<strings>"), mode="patches", level="none")  # ValueError
@example(cloud=Cloud(np.r_[table_scene(np.random.default_rng(0)), [[1e8, 0.0, 0.0]]], source="<one stray point>"), mode="tabletop",
         level="none")  # open3d RuntimeError "voxel_size is too small"
def test_segment_gives_primitives_or_a_cloud_error(cloud: Cloud, mode: str, level: str) -> None:
    params = PARAMS[mode].with_overrides(level="none" if level == "none" else None)
    transform = np.eye(4) if level == "transform" else None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            seg = segment(cloud, params, transform=transform)
    except CloudError as exc:
        assert cloud.source in str(exc)
        event(f"{mode}: CloudError")
        return
    check_segmentation(seg)
    event(f"{mode}: {seg.n_segments} segment(s)")


# ---------------------------------------------------------------- files
def _sample_files() -> list[tuple[str, bytes]]:
    """Small valid clouds in each format, as bytes."""
    rng = np.random.default_rng(0)
    pts = table_scene(rng, 300)
    cloud = Cloud(pts, rng.random(pts.shape), (np.arange(len(pts)) % 3 - 1).astype(np.int64))
    legacy = cloud.to_open3d()
    out = []
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        write_cloud(folder / "binary.ply", cloud)
        o3d.io.write_point_cloud(str(folder / "ascii.ply"), legacy, write_ascii=True)
        o3d.io.write_point_cloud(str(folder / "binary.pcd"), legacy)
        o3d.io.write_point_cloud(str(folder / "ascii.pcd"), legacy, write_ascii=True)
        o3d.io.write_point_cloud(str(folder / "compressed.pcd"), legacy, compressed=True)
        np.savetxt(folder / "plain.xyz", pts)
        for f in sorted(folder.iterdir()):
            out.append((f.suffix, f.read_bytes()))
    return out


SAMPLES = _sample_files()
SAMPLE = dict(zip(["ascii.pcd", "ascii.ply", "binary.pcd", "binary.ply", "compressed.pcd", "plain.xyz"], (d for _, d in SAMPLES)))


@st.composite
def cloud_files(draw: st.DrawFn) -> tuple[str, bytes]:
    suffix, data = draw(st.sampled_from(SAMPLES))
    return suffix, draw(mutated_bytes(data))


# A damaged XYZ file the fuzzing found (a NUL byte inside a number, then a truncated line).
XYZ_WITH_NUL = (
    b'4.108850619643629187e-01 -6.906398587083890650e-01 -2.088941381331243738e-04\n'
    b'-1.377079428191415822e+00 -1.450417093414412717e+00 -1.604575090735762882e-03\n'
    b'9.398107176008174690e-01 1.238266731833165046e+00 -1.736778393505041939e-03\n'
    b'3.199073273015395902e-01 6.884896829519950856e-01 8.50788\x008516416473946e-04\n'
    b'1.308749743962684953e-01 1.305217271363304565e+00 -2.0609609'
)


PLY_HEAD = b"ply\nformat %s 1.0\nelement vertex %d\nproperty float x\nproperty float y\nproperty float z\nend_header\n"


def check_read(path: Path) -> Cloud | None:
    try:
        cloud = read_cloud(path)
    except CloudError as exc:
        assert str(path) in str(exc)
        return None
    n = len(cloud.points)
    assert n > 0 and cloud.points.shape == (n, 3) and cloud.points.dtype == np.float64
    assert cloud.colors is None or cloud.colors.shape == (n, 3)
    assert cloud.truth is None or cloud.truth.shape == (n,)
    try:  # and what was read goes on through preparation, or is refused there
        prepare(cloud, PARAMS["patches"].with_overrides(level="none"))
    except CloudError as exc:
        assert str(path) in str(exc)
    return cloud


@fuzz(400)
@given(case=cloud_files())
@example(case=(".ply", SAMPLE["binary.ply"][: len(SAMPLE["binary.ply"]) // 2]))  # cut in half: read as zero-filled points
@example(case=(".pcd", SAMPLE["binary.pcd"][:-7]))  # missing its last bytes: read in full, the last point zero
@example(case=(".ply", SAMPLE["ascii.ply"][:-9]))  # last line cut short
@example(case=(".ply", PLY_HEAD % (b"binary_little_endian", 10**12) + bytes(24)))  # open3d RuntimeError (allocation)
@example(case=(".ply", PLY_HEAD % (b"ascii", 5) + b"1 2 3\n"))  # 5 vertices declared, 1 given: 4 zero points
@example(case=(".ply", b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float a\nend_header\n1\n2\n"))  # RuntimeError: no x, y, z
@example(case=(".pcd", b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                       b"POINTS 999999999999\nDATA binary\n" + bytes(12)))  # RuntimeError (allocation)
@example(case=(".ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
                       b"property float truth\nend_header\n1 2 3 nan\n"))  # NaN cast to an int64 object index
@example(case=(".xyz", XYZ_WITH_NUL))  # open3d's tensor reader corrupted the heap on it: "free(): invalid size"
@example(case=(".pcd", b'\xf7\x14\xa1\xfc\xbb\x95S\xb90.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\nS'))  # a damaged header without SIZE, WIDTH or POINTS: open3d took 21 GB and was OOM-killed
def test_mutated_cloud_files(tmp_path: Path, case: tuple[str, bytes]) -> None:
    suffix, data = case
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(data)
    event(f"{suffix}: " + ("read" if check_read(path) is not None else "CloudError"))


@pytest.mark.parametrize(("suffix", "data"), SAMPLES, ids=[f"{s}-{i}" for i, (s, _) in enumerate(SAMPLES)])
def test_unchanged_sample_files_read_whole(tmp_path: Path, suffix: str, data: bytes) -> None:
    path = tmp_path / f"sample{suffix}"
    path.write_bytes(data)
    cloud = check_read(path)
    assert cloud is not None and len(cloud) == 510 and np.isfinite(cloud.points).all()
