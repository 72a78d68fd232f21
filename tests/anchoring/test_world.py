"""The world model on hand-made detections: matching, tracks, context beyond the view, retirement, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.anchoring import (
    AnchorMatcher,
    DetectionError,
    Detections,
    ObservationBank,
    World,
    WorldParams,
    pair_features,
    simulated_pairs,
    train_crf,
    train_matcher,
)
from kbrec.geometry import Camera, rotation_z
from kbrec.synth import SceneGenerator


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


@pytest.fixture(scope="module")
def matcher(tabletop):
    return train_matcher(tabletop, n_scenes=100, random_state=0)


@pytest.fixture(scope="module")
def crf(tabletop):
    return train_crf(tabletop, n_scenes=300, random_state=0)


@pytest.fixture(scope="module")
def scene(tabletop):
    return SceneGenerator(tabletop, random_state=5).sample(1)


def looking_at(x: float, y: float) -> Camera:
    """A camera 0.9 m from (x, y) on the table, looking at it."""
    return Camera((x + 0.9, y, 1.3), (x, y, 0.75), fov_deg=40)


def boxes(centres, extents=(0.2, 0.03, 0.015), confidence=None, tracks=None) -> Detections:
    c = np.asarray(centres, float)
    n = len(c)
    return Detections(c, rotation_z(np.zeros(n)), np.tile(extents, (n, 1)), confidence,
                      None if tracks is None else np.asarray(tracks, dtype=str),
                      support_centre=np.array([0.0, 0.0, 0.75]),
                      support_polygon=np.array([[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]))


def test_the_same_objects_seen_again_keep_their_anchors(tabletop, matcher, crf, scene) -> None:
    world = World(tabletop, crf, matcher=matcher)
    det = Detections.from_scene(scene)
    first = world.observe(det, looking_at(0, 0), timestamp=0.0)
    assert len(first.created) == len(det) == len(world)
    moved = Detections(det.centroid + np.random.default_rng(0).normal(0, 0.005, det.centroid.shape), det.axes,
                       det.extents * 0.97, det.confidence, None, det.measured, det.support_centre, det.support_polygon)
    second = world.observe(moved, looking_at(0, 0), timestamp=1.0)
    assert second.created == () and len(world) == len(det)
    assert [o.anchor_id for o in second.objects] == [o.anchor_id for o in first.objects]
    anchor = world.anchor(first.objects[0].anchor_id)
    assert anchor.observations == 2 and anchor.first_seen == 0.0 and anchor.last_seen == 1.0
    assert abs(sum(anchor.distribution.values()) - 1) < 1e-6  # BP marginals are float32


def test_a_track_id_matches_at_once_even_far_away(tabletop, matcher) -> None:
    world = World(tabletop, None, matcher=matcher)
    a = world.observe(boxes([[0.0, 0.0, 0.76]], tracks=["t7"]), looking_at(0, 0), timestamp=0)
    b = world.observe(boxes([[0.5, 0.3, 0.76]], tracks=["t7"]), looking_at(0.5, 0.3), timestamp=1)
    assert b.created == () and b.objects[0].anchor_id == a.objects[0].anchor_id
    assert world.anchor(a.objects[0].anchor_id).centroid[0] > 0.0  # the geometry moved towards the new observation


def test_far_apart_detections_make_new_anchors(tabletop, matcher) -> None:
    world = World(tabletop, None, matcher=matcher)
    world.observe(boxes([[0.0, 0.0, 0.76]]), looking_at(0, 0), timestamp=0)
    r = world.observe(boxes([[0.5, 0.0, 0.76]]), looking_at(0.5, 0), timestamp=1)
    assert len(r.created) == 1 and len(world) == 2


def test_out_of_view_anchors_within_context_range_join_the_scene_graph(tabletop, matcher, crf) -> None:
    world = World(tabletop, crf, matcher=matcher)
    # Two forks 0.15 m apart, then a chain: one 0.15 m further (in range of the second), one far away.
    world.observe(boxes([[0.0, 0.0, 0.76], [0.0, 0.15, 0.76], [0.0, 0.30, 0.76], [0.0, -0.6, 0.76]]),
                  looking_at(0, 0), timestamp=0)
    world.observe(boxes([[0.0, 0.0, 0.76], [0.0, 0.15, 0.76], [0.0, 0.30, 0.76], [0.0, -0.6, 0.76]]),
                  looking_at(0, 0), timestamp=1)
    r = world.observe(boxes([[0.0, 0.0, 0.76]]), Camera((0.6, 0.0, 1.0), (0.0, 0.0, 0.75), fov_deg=8), timestamp=2)
    ids = [a.id for a in world.anchors()]
    assert set(r.context) == {ids[1], ids[2]}  # recursively through the middle one; not the far one
    g = r.graph
    assert g.number_of_nodes() == 3 and not g.nodes[ids[1]]["in_view"]
    no_context = world.with_params(use_context=False)
    assert no_context.params.use_context is False and len(no_context) == 0


def test_anchors_seen_to_be_absent_are_retired(tabletop, matcher) -> None:
    world = World(tabletop, None, matcher=matcher, params=WorldParams(miss_limit=2))
    first = world.observe(boxes([[0.0, 0.0, 0.76], [0.3, 0.0, 0.76]]), looking_at(0.15, 0), timestamp=0)
    gone = first.objects[1].anchor_id
    r1 = world.observe(boxes([[0.0, 0.0, 0.76]]), looking_at(0.15, 0), timestamp=1)
    assert world.anchor(gone).misses == 1 and world.anchor(gone).existence == 0.5
    r2 = world.observe(boxes([[0.0, 0.0, 0.76]]), looking_at(0.15, 0), timestamp=2)
    assert r1.retired == () and r2.retired == (gone,)
    with pytest.raises(KeyError, match="retired"):
        world.anchor(gone)
    # Out of view, an anchor is kept however long it is not seen (up to max_unseen).
    world.observe(boxes([[0.0, 0.0, 0.76]]), Camera((5, 5, 1.3), (6, 6, 0.75)), timestamp=3)
    assert len(world) == 1
    aged = world.observe(boxes([]), Camera((5, 5, 1.3), (6, 6, 0.75)), timestamp=1000.0)
    assert len(aged.retired) == 1 and len(world) == 0


def test_bad_frames_fail_clearly_and_change_nothing(tabletop, matcher) -> None:
    world = World(tabletop, None, matcher=matcher)
    world.observe(boxes([[0.0, 0.0, 0.76]]), looking_at(0, 0), timestamp=5.0)
    before = world.anchors()
    with pytest.raises(DetectionError, match="timestamp 4.0 is before the previous frame's 5.0"):
        world.observe(boxes([[0.0, 0.0, 0.76]]), looking_at(0, 0), timestamp=4.0)
    with pytest.raises(DetectionError, match="confidence vectors have 3 entries, but the world knows 9 classes"):
        world.observe(boxes([[0.0, 0.0, 0.76]], confidence=np.ones((1, 3)) / 3), looking_at(0, 0), timestamp=6.0)
    assert world.anchors() == before


def test_bad_rows_are_dropped_or_normalised_and_said(tabletop, matcher) -> None:
    world = World(tabletop, None, matcher=matcher)
    conf = np.full((3, 9), 1.0)  # sums to 9: normalised
    conf[2] = np.nan
    det = boxes([[0.0, 0.0, 0.76], [np.nan, 0.0, 0.76], [0.3, 0.0, 0.76]], confidence=conf)
    r = world.observe(det, looking_at(0, 0), timestamp=0)
    assert [o.detection for o in r.objects] == [0, 2]
    assert any("dropped detection 1" in n for n in r.notes)
    assert any("normalised 1 confidence vector" in n for n in r.notes)
    assert any("detection 2: confidence has NaN" in n for n in r.notes)
    empty = world.observe(boxes(np.zeros((0, 3))), looking_at(0, 0), timestamp=1)
    assert empty.objects == () and len(world) == 2


def test_duplicates_of_one_object_are_merged(tabletop, matcher) -> None:
    world = World(tabletop, None, matcher=matcher)
    # A partial view (a small box) first, then the whole plate whose box contains it but is too different to match.
    world.observe(boxes([[0.10, 0.0, 0.76]], extents=(0.08, 0.05, 0.02)), looking_at(0, 0), timestamp=0)
    world.observe(boxes([[0.5, 0.3, 0.76]]), looking_at(0, 0), timestamp=1)
    r = world.observe(boxes([[0.0, 0.0, 0.76]], extents=(0.27, 0.26, 0.025)), looking_at(0, 0), timestamp=2)
    assert len(world) == 2 and len(r.retired) <= 1
    plate = world.anchor(r.objects[0].anchor_id)
    assert plate.extents[0] > 0.2 and plate.first_seen == 0.0


def test_world_frame_is_fast_enough_to_matter(tabletop, matcher, crf, scene) -> None:
    world = World(tabletop, crf, matcher=matcher)
    r = world.observe(Detections.from_scene(scene), looking_at(0, 0), timestamp=0)
    assert r.seconds < 1.0  # the benchmark measures the real figure; this only catches a pathological slowdown


def test_matcher_numpy_prediction_file_round_trip(tmp_path, tabletop) -> None:
    batch = SceneGenerator(tabletop, random_state=1).sample(80)
    x, y = simulated_pairs(batch.primitives.centroid, batch.primitives.extents, batch.labels, batch.scene_of, None, random_state=0)
    assert set(np.unique(y)) == {0, 1}
    m = AnchorMatcher(random_state=0).fit(x, y)
    p = m.predict_proba(x)
    assert np.mean((p >= 0.5) == (y == 1)) > 0.85
    again = AnchorMatcher.load(m.save(tmp_path / "matcher.npz"))
    np.testing.assert_allclose(again.predict_proba(x), p)
    close = pair_features(np.zeros((1, 3)), np.full((1, 3), 0.1), None, np.full((1, 3), 0.005), np.full((1, 3), 0.1), None)
    far = pair_features(np.zeros((1, 3)), np.full((1, 3), 0.1), None, np.full((1, 3), 0.2), np.full((1, 3), 0.1), None)
    assert m.predict_proba(close)[0] > 0.8 > m.predict_proba(far)[0]


def test_observation_bank_samples_its_classes(tmp_path, tabletop) -> None:
    k = len(tabletop.class_names)
    vectors = np.eye(k)[[0, 0, 1]]
    bank = ObservationBank(tabletop.class_names, vectors, np.array([0, 0, 1]), np.full((3, 3), 0.5), np.zeros((3, 3)))
    out = bank.sample(np.array([0, 1, 2, -1]), random_state=0)
    np.testing.assert_allclose(out[0], vectors[0])
    np.testing.assert_allclose(out[1], vectors[2])
    assert out[2, 2] > 0.5 and np.allclose(out[3], 1 / k)  # unseen class: smoothed one-hot; unlabelled: uniform
    batch = SceneGenerator(tabletop, random_state=1).sample(5)
    perceived = bank.perceive(batch, random_state=0)
    assert perceived.confidence.shape == (batch.n_nodes, k)
    seen = np.isin(batch.labels, [0, 1])
    from kbrec.perception import upright_frame

    ext_true, _ = upright_frame(batch.primitives)
    ext_seen, _ = upright_frame(perceived.primitives)
    np.testing.assert_allclose(ext_seen[seen], 0.5 * ext_true[seen], rtol=1e-9)
    again = ObservationBank.load(bank.save(tmp_path / "bank.npz"))
    np.testing.assert_allclose(again.vectors, bank.vectors)


def test_an_anchor_that_fits_no_class_is_unknown_with_its_nearest_classes(tabletop, matcher, crf) -> None:
    det = boxes([[0.0, 0.0, 0.80], [0.3, 0.2, 1.05]], extents=(0.2, 0.03, 0.015))
    det = Detections(det.centroid, det.axes, np.array([[0.2, 0.03, 0.015], [1.2, 0.9, 0.6]]), None, None,
                     support_centre=det.support_centre, support_polygon=det.support_polygon)
    world = World(tabletop, crf, matcher=matcher)
    world.observe(det, looking_at(0.0, 0.0), timestamp=1.0)
    knife, crate = sorted(world.anchors(), key=lambda a: a.extents[0])
    assert crate.unknown and min(crate.atypicality.values()) > 1.0  # a 1.2 m crate on a restaurant table
    assert not knife.unknown and min(knife.atypicality.values()) <= 1.0
    lenient = World(tabletop, crf, matcher=matcher, params=WorldParams(reject=False))
    lenient.observe(det, looking_at(0.0, 0.0), timestamp=1.0)
    assert not any(a.unknown for a in lenient.anchors())
