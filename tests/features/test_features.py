"""Features: the registry mirrors the ontology's computations; known scenes give known values; missing is NaN."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.features import PAIRWISE, UNARY, FeatureExtractor, context_edges
from kbrec.kb import load_ontology
from kbrec.scenes import make_header, read_scenes

from ..conftest import ONTOLOGIES


def write(tmp_path: Path, scenes: list[dict], classes: tuple[str, ...]) -> Path:
    path = tmp_path / "scenes.json"
    path.write_text(json.dumps({"header": make_header(classes=classes), "scenes": scenes}))
    return path


def patch(oid: str, label: str, centroid, normal, extents, axis=(1.0, 0.0, 0.0)) -> dict:
    return {"id": oid, "label": label, "geometry": {"type": "patch", "centroid": list(centroid), "normal": list(normal),
                                                    "extents": list(extents), "axis": list(axis)}}


def box(oid: str, label: str, centroid, extents, **extra) -> dict:
    return {"id": oid, "label": label, "geometry": {"type": "box", "centroid": list(centroid), "extents": list(extents)}, **extra}


def test_registry_matches_core_computations() -> None:
    kb = load_ontology(ONTOLOGIES / "core.owl")
    rows = kb.query("computations")
    unary = {r["computation"] for r in rows if str(r["kind"]).endswith("UnaryComputation")}
    pairwise = {r["computation"] for r in rows if str(r["kind"]).endswith("PairwiseComputation")}
    assert set(UNARY) == unary and set(PAIRWISE) == pairwise


def test_office_features_of_a_known_scene(tmp_path: Path) -> None:
    office = load_domain("office")
    scenes = [{"id": "desk", "objects": [
        patch("top", "TableTop", (0, 0, 0.74), (0, 0, 1), (1.2, 0.8)),
        patch("screen", "ComputerScreen", (0.0, 0.2, 0.74 + 0.15), (0, -1, 0), (0.5, 0.3)),
        patch("wall", "Wall", (0, 3.0, 1.3), (0, -1, 0), (3.0, 1.5)),
    ]}]
    batch = read_scenes(write(tmp_path, scenes, office.class_names))
    fx = FeatureExtractor(office, "#4", representation="raw")  # the computations' own values
    assert fx.unary_names == ("centroidHeight", "orientation", "boundingBoxArea", "elongation")
    assert fx.pairwise_names == ("perpendicularity", "onUnder", "verticalCentroidDistance", "areaRatio", "elongationRatio")
    g = fx.transform(batch)
    assert g.node_features[0] == pytest.approx([0.74, 0.0, 0.96, 1.5])
    assert g.node_features[1] == pytest.approx([0.89, 90.0, 0.15, 5 / 3])
    assert g.edges.tolist() == [[0, 1]]  # the wall is 2.6 m from the desk, beyond the 1 m context range
    perp, on_under, dz, area_ratio, elong_ratio = g.edge_features[0]
    assert (perp, on_under, dz) == pytest.approx((1.0, -1.0, 0.74 - 0.89))  # the top is under the screen
    assert area_ratio == pytest.approx(0.96 / 0.15) and elong_ratio == pytest.approx(1.5 / (5 / 3))


def test_tabletop_support_features(tmp_path: Path) -> None:
    tabletop = load_domain("tabletop")
    support = {"centroid": [0, 0, 0.75], "polygon": [[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]}
    scenes = [{"id": "t", "support": support, "objects": [
        box("plate", "Plate", (0.0, -0.3, 0.7625), (0.26, 0.26, 0.025)),
        box("glass", "Glass", (0.3, 0.0, 0.815), (0.075, 0.075, 0.13)),
    ]}]
    g = FeatureExtractor(tabletop, representation="raw").transform(read_scenes(write(tmp_path, scenes, tabletop.class_names)))
    names = g.unary_names
    plate = dict(zip(names, g.node_features[0]))
    assert plate["distanceFromSupportCentre"] == pytest.approx(0.3)
    assert plate["distanceFromSupportBorder"] == pytest.approx(0.15)
    assert plate["horizontalElongation"] == pytest.approx(1.0)
    assert plate["verticalElongation"] == pytest.approx(0.025 / 0.26)
    edge = dict(zip(g.pairwise_names, g.edge_features[0]))
    assert edge["angleFromSupportCentre"] == pytest.approx(90.0)
    assert edge["horizontalCentroidDistance"] == pytest.approx(np.hypot(0.3, 0.3))
    assert edge["supportBorderDistanceDifference"] == pytest.approx(0.15 - 0.4)


def test_missing_and_measured_features(tmp_path: Path) -> None:
    home = load_domain("home")
    scenes = [{"id": "room", "objects": [
        box("a", "Bottle", (0, 0, 0.9), (0.07, 0.07, 0.25), features={"planarity": 0.15}),
        box("b", "Counter", (0, 0.2, 0.45), (2.0, 0.6, 0.9), features={"centroidHeight": 0.5}),
    ]}]
    g = FeatureExtractor(home).transform(read_scenes(write(tmp_path, scenes, home.class_names)))
    col = {n: k for k, n in enumerate(g.unary_names)}
    assert g.node_features[0, col["planarity"]] == pytest.approx(0.15)       # measured, used as given
    assert np.isnan(g.node_features[1, col["planarity"]])                    # measured nowhere: missing, not an error
    assert np.isnan(g.node_features[:, col["colorHueVariation"]]).all()
    assert g.node_features[1, col["centroidHeight"]] == pytest.approx(0.5)   # a given value overrides the computation
    assert g.node_features[0, col["centroidHeight"]] == pytest.approx(0.9)


def test_support_features_without_support_are_missing(tmp_path: Path) -> None:
    tabletop = load_domain("tabletop")
    scenes = [{"id": "t", "objects": [box("m", "Mug", (0, 0, 0.8), (0.11, 0.08, 0.1))]}]
    g = FeatureExtractor(tabletop, representation="raw").transform(read_scenes(write(tmp_path, scenes, tabletop.class_names)))
    col = {n: k for k, n in enumerate(g.unary_names)}
    assert np.isnan(g.node_features[0, col["distanceFromSupportBorder"]])
    assert g.node_features[0, col["volume"]] == pytest.approx(0.11 * 0.08 * 0.1)


def test_edges_from_file_are_kept_and_context_edges_otherwise(tmp_path: Path) -> None:
    office = load_domain("office")
    objects = [patch("a", "Floor", (0, 0, 0), (0, 0, 1), (2, 2)), patch("b", "Wall", (5, 0, 1.3), (1, 0, 0), (3, 1.5), axis=(0, 1, 0)),
               patch("c", "Wall", (1.5, 0, 1.3), (1, 0, 0), (3, 1.5), axis=(0, 1, 0))]
    batch = read_scenes(write(tmp_path, [{"id": "s", "objects": objects, "edges": [["a", "b"]]}], office.class_names))
    assert FeatureExtractor(office).edges(batch).tolist() == [[0, 1]]
    computed = context_edges(batch.node_ptr, batch.primitives, office.context_range)
    assert computed.tolist() == [[0, 2]]  # c's gap to the floor: 0.5 m horizontally and 0.55 m vertically


def test_unknown_feature_set_is_a_clear_error() -> None:
    with pytest.raises(KeyError, match="No feature set 'config9'"):
        FeatureExtractor(load_domain("office"), "config9")


def test_the_ontology_representation_logs_scale_free_features_and_measures_each_class(tmp_path: Path) -> None:
    """Log scales for what core.owl marks kbrec:logScale, and per class the robust distance and side of each
    property's typical value (derived through kbrec:multiplies for a product such as a horizontal area)."""
    tabletop = load_domain("tabletop")
    support = {"centroid": [0, 0, 0.75], "polygon": [[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]}
    scenes = [{"id": "t", "support": support, "objects": [box("plate", "Plate", (0.0, -0.3, 0.7625), (0.26, 0.26, 0.025))]}]
    batch = read_scenes(write(tmp_path, scenes, tabletop.class_names))
    raw = FeatureExtractor(tabletop, representation="raw").transform(batch)
    shaped = FeatureExtractor(tabletop).transform(batch)
    col = {n: k for k, n in enumerate(shaped.unary_names)}
    assert shaped.representation == "ontology" and raw.class_features is None
    assert shaped.node_features[0, col["horizontalArea"]] == pytest.approx(np.log(0.26 * 0.26))
    assert shaped.node_features[0, col["distanceFromSupportBorder"]] == pytest.approx(0.15)  # not scale-free: as is
    assert "horizontalArea:distance" in shaped.class_feature_names and "volume:side" in shaped.class_feature_names
    plate, bowl = tabletop.class_names.index("Plate"), tabletop.class_names.index("Bowl")
    area = shaped.class_feature_names.index("horizontalArea:distance")
    typical = tabletop.typical_values_of(tabletop.resolve_class("Plate").iri)
    length = next(v.mean for p, v in typical.items() if p.endswith("#hasLength"))
    width = next(v.mean for p, v in typical.items() if p.endswith("#hasWidth"))
    assert np.log(length * width) == pytest.approx(np.log(0.26 * 0.26), abs=0.2)  # the plate is a typical plate
    assert shaped.class_features[0, plate, area] < 0.5 < shaped.class_features[0, bowl, area]
    side = shaped.class_feature_names.index("horizontalArea:side")
    assert 0 < shaped.class_features[0, bowl, side] < 1  # larger than a typical bowl: positive, bounded
