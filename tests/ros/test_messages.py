"""Anchors as vision_msgs detections and RViz markers, and a detector's Detection3DArray as kbrec detections."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec.anchoring import Anchor, check_detections
from kbrec.geometry import rotation_z
from kbrec.ros import (
    BOX_NAMESPACE,
    DETECTION3D_ARRAY,
    LABEL_NAMESPACE,
    MARKER_ARRAY,
    anchor_markers,
    anchors_to_detections,
    detections_from_msg,
    marker_id,
    typestore,
)
from tests.ros.bags import detection_array


def through_cdr(msg, msgtype):
    store = typestore()
    return store.deserialize_cdr(store.serialize_cdr(msg, msgtype), msgtype)


def anchor(i: int, name: str, dist: dict[str, float], yaw: float = 0.0) -> Anchor:
    axes = rotation_z(np.array([yaw]))[0]
    return Anchor(id=f"anchor-{i:06d}", class_name=name, probability=dist[name], distribution=dist,
                  centroid=(0.1 * i, 0.2, 0.78), extents=(0.2, 0.03, 0.015), axes=tuple(tuple(map(float, r)) for r in axes),
                  last_seen=1.0, observations=2)


@pytest.fixture
def anchors(tabletop):
    names = tabletop.class_names
    fork = {n: 0.0 for n in names} | {"Fork": 0.7, "Knife": 0.2, "Spoon": 0.1}
    plate = {n: 0.05 for n in names} | {"Plate": 1.0 - 0.05 * (len(names) - 1)}
    return [anchor(3, "Fork", fork, yaw=0.6), anchor(12, "Plate", plate)]


def test_anchors_become_detections_that_a_detector_reader_takes_back(tabletop, anchors) -> None:
    msg = through_cdr(anchors_to_detections(anchors, frame_id="map", stamp=5_000_000_123), DETECTION3D_ARRAY)
    assert msg.header.frame_id == "map" and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 123)
    assert [d.id for d in msg.detections] == ["anchor-000003", "anchor-000012"]
    fork = msg.detections[0]
    scores = [r.hypothesis.score for r in fork.results]
    assert [r.hypothesis.class_id for r in fork.results[:3]] == ["Fork", "Knife", "Spoon"]
    assert scores == sorted(scores, reverse=True) and len(scores) == len(tabletop.class_names)
    assert (fork.bbox.size.x, fork.bbox.size.y, fork.bbox.size.z) == (0.2, 0.03, 0.015)
    # ... and read back as detections they are the same boxes with the same distribution
    det, notes = detections_from_msg(msg, tabletop)
    assert notes == []
    np.testing.assert_allclose(det.centroid, [a.centroid for a in anchors])
    np.testing.assert_allclose(det.axes, [np.array(a.axes) for a in anchors], atol=1e-12)
    np.testing.assert_allclose(det.confidence[0], [anchors[0].distribution[n] for n in tabletop.class_names])
    assert list(det.track_ids) == ["anchor-000003", "anchor-000012"]


def test_hypotheses_by_label_or_iri_and_unknown_classes(tabletop, table_scenes) -> None:
    msg = detection_array(table_scenes, [0, 1, 2], 0)
    mug = tabletop.resolve_class("Mug")
    msg.detections[0].results[0].hypothesis.class_id = mug.iri
    msg.detections[0].results[1].hypothesis.class_id = "teapot"
    for r in msg.detections[1].results:
        r.hypothesis.class_id = "teapot"
    msg.detections[2].results[0].hypothesis.class_id = "mug"  # a label, in lower case
    det, notes = detections_from_msg(msg, tabletop)
    k = tabletop.class_names.index("Mug")
    assert det.confidence[0, k] == 0.8 and det.confidence[0].sum() == pytest.approx(0.8)
    assert np.isnan(det.confidence[1]).all()  # no hypothesis of a domain class: unknown
    assert det.confidence[2, k] == 0.8
    assert notes == ["hypotheses of classes not in domain tabletop passed over: 'teapot' (x3)"]
    checked, _, kept = check_detections(det, len(tabletop.class_names))
    assert len(kept) == 3 and checked.confidence[0].sum() == pytest.approx(1.0)


def test_detections_in_a_camera_frame_are_moved_into_the_world(tabletop, table_scenes) -> None:
    msg = detection_array(table_scenes, [0], 0, frame_id="camera")
    t = np.eye(4)
    t[:3, :3] = rotation_z(np.array([np.pi / 2]))[0]
    t[:3, 3] = (1.0, 0.0, 0.5)
    det, _ = detections_from_msg(msg, tabletop, transform=t)
    c = table_scenes.primitives.centroid[0]
    np.testing.assert_allclose(det.centroid[0], [1.0 - c[1], c[0], c[2] + 0.5], atol=1e-9)
    np.testing.assert_allclose(det.axes[0], t[:3, :3] @ table_scenes.primitives.axes[0], atol=1e-9)


def test_a_zero_quaternion_is_an_unrotated_box(tabletop, table_scenes) -> None:
    msg = detection_array(table_scenes, [0], 0)
    o = msg.detections[0].bbox.center.orientation
    o.x = o.y = o.z = o.w = 0.0
    det, notes = detections_from_msg(msg, tabletop)
    np.testing.assert_allclose(det.axes[0], np.eye(3))
    assert notes == ["1 detection(s) with a zero quaternion taken as unrotated boxes"]


def test_markers_keep_their_ids_and_retired_anchors_are_deleted(tabletop, anchors) -> None:
    msg = through_cdr(anchor_markers(anchors, ["anchor-000007"], class_names=tabletop.class_names, frame_id="map",
                                     stamp=1), MARKER_ARRAY)
    m = msg.markers
    cube, text, add, delete = m[0].CUBE, m[0].TEXT_VIEW_FACING, m[0].ADD, m[0].DELETE
    assert [(x.ns, x.id, x.type, x.action) for x in m] == [
        (BOX_NAMESPACE, 3, cube, add), (LABEL_NAMESPACE, 3, text, add), (BOX_NAMESPACE, 12, cube, add),
        (LABEL_NAMESPACE, 12, text, add), (BOX_NAMESPACE, 7, 0, delete), (LABEL_NAMESPACE, 7, 0, delete)]
    assert m[1].text == "Fork 0.70" and m[1].pose.position.z > m[0].pose.position.z
    assert (m[0].scale.x, m[0].scale.y, m[0].scale.z) == (0.2, 0.03, 0.015) and 0 < m[0].color.a < 1
    assert m[0].color != m[2].color  # a colour per class
    assert all(x.header.frame_id == "map" for x in m)


def test_an_unknown_anchor_is_labelled_unknown_in_grey(tabletop, anchors) -> None:
    from dataclasses import replace

    odd = replace(anchors[0], unknown=True, atypicality={"Fork": 3.2})
    m = anchor_markers([odd, anchors[1]], class_names=tabletop.class_names, frame_id="map", stamp=1).markers
    assert m[1].text == "unknown (nearest Fork)" and m[3].text.endswith(f"{anchors[1].probability:.2f}")
    assert m[0].color.r == m[0].color.g == m[0].color.b


def test_marker_ids_of_other_ids_are_stable_hashes() -> None:
    assert marker_id("anchor-000042") == 42
    assert marker_id("seg-x") == marker_id("seg-x") and 0 <= marker_id("seg-x") < 2**31
