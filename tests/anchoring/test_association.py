"""The association steps one at a time, on an anchor table: match, create, fuse, merge, retire, compact, support."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.anchoring import Detections, WorldParams, train_matcher
from kbrec.anchoring._association import (FusedSupport, Identities, anchor_ids, compact, create, fuse, fuse_support,
                                          match, merge_duplicates, retire)
from kbrec.anchoring._table import AnchorTable
from kbrec.geometry import Camera, rotation_z

PARAMS = WorldParams()
K = 9


@pytest.fixture(scope="module")
def matcher():
    return train_matcher(load_domain("tabletop"), n_scenes=60, random_state=0)


def boxes(centres, extents=(0.2, 0.03, 0.015), tracks=None, polygon=None) -> Detections:
    c = np.asarray(centres, float).reshape(-1, 3)
    n = len(c)
    return Detections(c, rotation_z(np.zeros(n)), np.tile(np.asarray(extents, float), (n, 1)), None,
                      None if tracks is None else np.asarray(tracks, dtype=str),
                      support_centre=np.array([0.0, 0.0, 0.75]), support_polygon=polygon)


def created(table: AnchorTable, ids: Identities, det: Detections, t: float) -> np.ndarray:
    """New anchors for every detection of a first frame, fused."""
    rows = create(table, ids, len(det), t)
    fuse(table, det, rows, t, ids.tracks, PARAMS)
    return rows


def test_an_empty_table_matches_nothing_and_new_anchors_get_the_next_serials(matcher) -> None:
    table, ids = AnchorTable(K, ()), Identities()
    det = boxes([[0, 0, 0.76], [0.5, 0, 0.76]])
    assert match(table, det, ids.tracks, matcher, PARAMS).tolist() == [-1, -1]
    rows = create(table, ids, 2, 3.0)
    assert rows.tolist() == [0, 1] and ids.next_serial == 2 and table.first_seen[rows].tolist() == [3.0, 3.0]
    assert anchor_ids(table, rows) == ["anchor-000000", "anchor-000001"]
    assert len(create(table, ids, 0, 4.0)) == 0 and ids.next_serial == 2


def test_a_detection_close_to_an_anchor_matches_it_and_is_fused_into_it(matcher) -> None:
    table, ids = AnchorTable(K, ()), Identities()
    created(table, ids, boxes([[0, 0, 0.76], [0.5, 0, 0.76]]), 0.0)
    rows = match(table, boxes([[0.51, 0, 0.76], [0.004, 0, 0.76]]), ids.tracks, matcher, PARAMS)
    assert rows.tolist() == [1, 0]
    fuse(table, boxes([[0.51, 0, 0.76], [0.004, 0, 0.76]]), rows, 1.0, ids.tracks, PARAMS)
    assert table.n_obs[:2].tolist() == [2, 2] and table.centroid[1, 0] == pytest.approx(0.505)


def test_a_track_id_wins_over_distance_and_is_forgotten_when_its_anchor_retires(matcher) -> None:
    table, ids = AnchorTable(K, ()), Identities()
    created(table, ids, boxes([[0, 0, 0.76]], tracks=["t1"]), 0.0)
    assert ids.tracks == {"t1": 0}
    assert match(table, boxes([[2, 2, 0.76]], tracks=["t1"]), ids.tracks, matcher, PARAMS).tolist() == [0]
    gone = retire(table, Camera((5, 5, 1.3), (6, 6, 0.75)), np.zeros(0, np.intp), 700.0, ids.tracks, PARAMS)
    assert gone.tolist() == [0] and not table.alive[0] and ids.tracks == {}


def test_an_anchor_missed_in_view_is_retired_after_the_miss_limit() -> None:
    table, ids = AnchorTable(K, ()), Identities()
    created(table, ids, boxes([[0, 0, 0.76], [0.3, 0, 0.76]]), 0.0)
    camera, params = Camera((1.05, 0, 1.3), (0.15, 0, 0.75), fov_deg=40), WorldParams(miss_limit=2)
    assert retire(table, camera, np.array([0]), 1.0, ids.tracks, params).tolist() == []
    assert table.misses[:2].tolist() == [0, 1]
    assert retire(table, camera, np.array([0]), 2.0, ids.tracks, params).tolist() == [1]


def test_a_partial_view_inside_a_fuller_box_is_merged_into_the_older_anchor() -> None:
    table, ids = AnchorTable(K, ()), Identities()
    created(table, ids, boxes([[0, 0, 0.76]], extents=(0.08, 0.08, 0.02)), 0.0)   # an early, partial view
    table.confidence[0], table.n_conf[0] = np.full(K, 1 / K), 1
    rows = np.array(create(table, ids, 1, 1.0))                                # the full plate, a new anchor
    fuse(table, boxes([[0.02, 0, 0.76]], extents=(0.26, 0.26, 0.02)), rows, 1.0, ids.tracks, PARAMS)
    before = rows.copy()
    merged, new, dropped = merge_duplicates(table, rows, np.array([True]), PARAMS)
    assert rows.tolist() == before.tolist()  # the inputs are not changed
    assert merged.tolist() == [0] and new.tolist() == [False] and dropped.tolist() == [1]
    assert table.alive[:2].tolist() == [True, False] and table.n_obs[0] == 2
    assert table.extents[0, 0] == pytest.approx(0.26)  # the survivor takes the fresh geometry


def test_compaction_drops_retired_rows_and_rebuilds_the_track_index() -> None:
    table, ids = AnchorTable(K, ()), Identities()
    rows = create(table, ids, 1100, 0.0)
    table.track[rows[-1]] = "last"
    ids.tracks["last"] = int(rows[-1])
    compact(table, ids)
    assert table.size == 1100  # not enough retired yet
    table.alive[:600] = False
    compact(table, ids)
    assert table.size == 500 and ids.tracks == {"last": 499} and table.serial[499] == 1099


def test_support_polygons_fuse_into_their_convex_hull() -> None:
    empty = FusedSupport()
    assert empty.supports().polygon.shape[0] == 1 and fuse_support(empty, boxes([[0, 0, 0.76]])) is empty
    square = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]])
    one = fuse_support(empty, boxes([[0, 0, 0.76]], polygon=square))
    two = fuse_support(one, boxes([[0, 0, 0.76]], polygon=square + [1.0, 0.0]))
    assert len(one.points) == 4 and one.height == 0.75 and len(two.points) == 4
    assert two.points[:, 0].min() == -0.5 and two.points[:, 0].max() == 1.5
    assert fuse_support(empty, boxes([[0, 0, 0.76]], polygon=np.zeros((3, 2)))) is empty  # degenerate: unchanged
