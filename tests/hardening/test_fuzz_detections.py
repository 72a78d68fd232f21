"""Fuzzing the world model's input: ``World.observe`` returns a FrameResult or raises DetectionError, and when it
raises, the world's anchors are exactly as before; ``check_detections`` keeps only usable rows."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from kbrec import load_domain
from kbrec.anchoring import DetectionError, Detections, FrameResult, World, check_detections, train_crf, train_matcher
from kbrec.geometry import Camera, rotation_z
from kbrec.synth import SceneGenerator
from tests.hardening.conftest import fuzz

CAMERA = Camera((1.5, 0.0, 1.3), (0.0, 0.0, 0.75))

# Coordinates near the float limit overflow inside numpy; those warnings are the expected noise of this test.
pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore::RuntimeWarning")]


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


@pytest.fixture(scope="module")
def models(tabletop):
    """A small CRF and matcher, trained once for the module (as tests/writeback/test_store.py does)."""
    return train_crf(tabletop, n_scenes=200, random_state=0), train_matcher(tabletop, n_scenes=50)


@pytest.fixture(scope="module")
def first_frame(tabletop) -> Detections:
    return Detections.from_scene(SceneGenerator(tabletop, random_state=5).sample(1))


def fresh_world(tabletop, models, first_frame) -> World:
    """A world that has seen one frame at t = 3 s (so that the fuzzed frame meets existing anchors)."""
    world = World(tabletop, models[0], matcher=models[1])
    world.observe(first_frame, CAMERA, timestamp=3.0)
    return world


# ---------------------------------------------------------------- strategies
# Coordinates up to 1e150: from about 1e154 on, distances overflow (see the known bugs at the end of this file).
values = st.one_of(st.floats(-1.0, 1.0), st.floats(0.0, 1.0),
                   st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -0.0, 1e-300, 1e15, -1e15, 1e20, 1e100, -1e150, 1e150]))


def arrays(shape: tuple[int, ...], elements: st.SearchStrategy[float] = values) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(np.float64, shape, elements=elements)


@st.composite
def detections(draw: st.DrawFn, k: int) -> Detections:
    n = draw(st.integers(0, 6))
    wrong = draw(st.integers(0, 5)) == 0  # one array in six frames has a shape that does not fit

    def shaped(shape: tuple[int, ...]) -> tuple[int, ...]:
        if wrong and draw(st.integers(0, 2)) == 0:
            return draw(st.sampled_from([(n + 1, *shape[1:]), shape[:-1], (*shape[:-1], shape[-1] + 1), ()]))
        return shape

    near_table = arrays((n, 3), st.floats(-0.6, 0.6)).map(lambda c: c + [0.0, 0.0, 0.8])
    centroid = draw(near_table | arrays(shaped((n, 3))))
    axes = draw(arrays((n,), st.floats(-4, 4)).map(rotation_z) | arrays(shaped((n, 3, 3))))
    extents = draw(arrays((n, 3), st.floats(0.0, 0.4)) | arrays(shaped((n, 3))) | arrays((n, 3), st.sampled_from([0.1, 1e20, 1e300])))
    confidence = draw(st.none() | arrays(shaped((n, k)), st.floats(0.0, 1.0)) | arrays(shaped((n, k)))
                      | arrays((n, draw(st.sampled_from([k - 1, k + 1, 1])))))
    tracks = draw(st.none() | st.lists(st.sampled_from(["", "t1", "t2", "t3"]), min_size=n, max_size=n).map(np.array)
                  | st.lists(st.sampled_from(["t1", "t2"]), max_size=n + 2).map(lambda t: np.array(t, dtype=str)))
    measured = draw(st.dictionaries(st.sampled_from(["planarity", "hasColorVariation", "zzz"]),
                                    arrays((n,)) | arrays(shaped((n,))), max_size=2))
    support_polygon = draw(st.none() | st.just(np.array([[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]))
                           | arrays((4, 2)) | arrays((2, 2)) | arrays((3, 3)) | arrays((0,)))
    support_centre = draw(st.none() | st.just(np.array([0.0, 0.0, 0.75])) | arrays((3,)))
    truth = draw(st.none() | st.just(np.array([f"obj{i}" for i in range(n)])) | st.just(np.array(["x"] * (n + 1))))
    return Detections(centroid, axes, extents, confidence, tracks, measured, support_centre, support_polygon, truth)


timestamps = st.one_of(st.none(), st.floats(3.0, 100.0), st.floats(0.0, 3.0), st.sampled_from([np.nan, np.inf, -np.inf]))


# ---------------------------------------------------------------- the properties
def assert_frame_result(result: FrameResult, det: Detections, k: int) -> None:
    assert isinstance(result, FrameResult)
    assert len(result.objects) == len(result.kept)
    assert all(0 <= i < len(det.centroid) for i in np.asarray(result.kept).tolist())
    for obj in result.objects:
        assert len(obj.distribution) == k
        d = np.array(obj.distribution)
        assert np.isfinite(d).all() and (d >= -1e-9).all() and abs(d.sum() - 1.0) < 1e-6, obj
        assert 0.0 <= obj.probability <= 1.0 + 1e-9


def observe_or_unchanged(world: World, det: Detections, timestamp: float | None) -> FrameResult | None:
    """The property: a FrameResult, or a DetectionError that leaves every anchor as it was."""
    k = len(world.class_names)
    before = world.anchors()
    try:
        result = world.observe(det, CAMERA, timestamp)
    except DetectionError as exc:
        assert world.anchors() == before, f"DetectionError ({exc}) but the anchors changed"
        return None
    assert_frame_result(result, det, k)
    for anchor in world.anchors():
        assert np.isfinite(anchor.centroid).all() and np.isfinite(anchor.extents).all(), anchor
        assert np.isfinite(list(anchor.distribution.values())).all(), anchor
    return result


@fuzz(300)
@given(data=st.data())
def test_observe_returns_a_result_or_leaves_the_world_unchanged(tabletop, models, first_frame, data: Any) -> None:
    det, timestamp = data.draw(detections(len(tabletop.class_names))), data.draw(timestamps)
    result = observe_or_unchanged(fresh_world(tabletop, models, first_frame), det, timestamp)
    event("DetectionError" if result is None else f"result with {len(result.objects)} object(s)")


def test_duplicate_track_ids_in_one_frame(tabletop, models, first_frame) -> None:
    det = Detections(np.array([[0.0, 0.0, 0.8], [0.05, 0.0, 0.8], [0.4, 0.2, 0.8]]), rotation_z(np.zeros(3)), np.full((3, 3), 0.1),
                     None, np.array(["t1", "t1", "t1"]))
    world = fresh_world(tabletop, models, first_frame)
    assert observe_or_unchanged(world, det, 4.0) is not None
    again = observe_or_unchanged(world, det, 5.0)
    assert again is not None and len({o.anchor_id for o in again.objects}) == 3


@fuzz(450)
@given(data=st.data())
def test_check_detections_keeps_only_usable_rows(data: Any) -> None:
    k = 9
    det = data.draw(detections(k))
    try:
        clean, notes, kept = check_detections(det, k)
    except DetectionError:
        event("DetectionError")
        return
    n = len(clean.centroid)
    assert len(kept) == n and clean.axes.shape == (n, 3, 3) and clean.extents.shape == (n, 3)
    assert np.isfinite(clean.centroid).all() and np.isfinite(clean.axes).all() and np.isfinite(clean.extents).all()
    assert (clean.extents >= 0).all()
    if clean.confidence is not None:
        assert clean.confidence.shape == (n, k)
        rows = clean.confidence[np.isfinite(clean.confidence).all(axis=1)]
        assert np.allclose(rows.sum(axis=1), 1.0) and (rows >= 0).all()
    assert len(clean.track_ids) == n
    event(f"kept {n}")


# ---------------------------------------------------------------- regressions found by widening the strategies above
# Each once escaped World.observe as a plain ValueError or was accepted as a malformed frame; all are DetectionError now.
def _frame(**changes: Any) -> Detections:
    fields = {"centroid": np.array([[0.0, 0.0, 0.8], [0.2, 0.0, 0.8]]), "axes": rotation_z(np.zeros(2)),
              "extents": np.full((2, 3), 0.1)}
    fields.update(changes)
    return Detections(**fields)


KNOWN_BUGS = [
    # scipy's cKDTree rejected coordinates whose squared distances overflow, after the frame's timestamp was taken.
    pytest.param(_frame(confidence=np.array([["a"] * 9] * 2)), 4.0, id="confidence-of-strings"),
    pytest.param(_frame(measured={"planarity": np.array(["x", "y"])}), 4.0, id="measured-of-strings"),
    pytest.param(_frame(), "soon", id="timestamp-a-string"),
    # reshape(-1, 3) turned a (3, 2) centroid array into two detections
    pytest.param(_frame(centroid=np.zeros((3, 2))), 4.0, id="centroid-3x2"),
]


@pytest.mark.parametrize(("det", "timestamp"), KNOWN_BUGS)
def test_detection_regressions(tabletop, models, first_frame, det: Detections, timestamp: Any) -> None:
    world = fresh_world(tabletop, models, first_frame)
    before = world.anchors()
    with pytest.raises(DetectionError):
        world.observe(det, CAMERA, timestamp)
    assert world.anchors() == before
    world.observe(first_frame, CAMERA, timestamp=3.5)  # "the world is left exactly as it was": its clock too


@pytest.mark.parametrize("huge", [{"extents": np.full((2, 3), 1e20)},
                                  {"centroid": np.array([[1e300, 0.0, 0.8], [0.2, 0.0, 0.8]])}], ids=["extents", "centroid"])
def test_geometry_beyond_1000_km_is_dropped_with_a_note(tabletop, models, first_frame, huge) -> None:
    """Regressions: extents of 1e20 m overflowed the CRF's float32 potentials (BP then ended in an IndexError after
    the anchors had been updated); a centroid of 1e300 m made scipy's KD-tree raise after the clock had moved."""
    world = fresh_world(tabletop, models, first_frame)
    result = world.observe(_frame(**huge), CAMERA, 4.0)
    assert len(result.objects) == (1 if "centroid" in huge else 0)  # the far rows dropped, the other kept
    assert any("beyond-1000-km" in note for note in result.notes)
    world.observe(first_frame, CAMERA, timestamp=5.0)
