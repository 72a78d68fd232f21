"""The domain model of each shipped ontology holds the expected classes, features and numbers."""

from __future__ import annotations

import json

import pytest

from kbrec import load_domain
from kbrec.domain import describe

OFFICE = ("ChairBackRest", "ChairSeat", "ComputerScreen", "Floor", "TableSide", "TableTop", "Wall")
HOME = ("Bed", "Bottle", "Cabinet", "Ceiling", "Chair", "Couch", "Counter", "Cushion", "Door", "Faucet", "Floor",
        "NightTable", "Picture", "Pillow", "Shelf", "Sink", "Table", "Toilet", "Wall", "Window")
TABLETOP = ("Bowl", "Fork", "Glass", "Knife", "MilkPot", "Mug", "Plate", "Spoon", "Vase")
K = "https://w3id.org/kbrec/ontologies/core#"


@pytest.fixture(scope="module")
def office():
    return load_domain("office")


@pytest.fixture(scope="module")
def home():
    return load_domain("home")


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


def test_qualitative_table_has_the_published_numbers(office) -> None:
    q = {v.name: v for v in office.qualitative_values}
    assert [v.name for v in office.qualitative_values] == ["null", "veryLow", "low", "medium", "high", "veryHigh"]
    assert (q["veryHigh"].occurrence_probability, q["high"].occurrence_probability,
            q["medium"].occurrence_probability, q["low"].occurrence_probability) == (0.9, 0.8, 0.6, 0.25)
    assert (q["veryHigh"].relation_probability, q["high"].relation_probability, q["null"].relation_probability) == (0.9, 0.75, 0.0)
    factors = [v.deviation_factor for v in office.qualitative_values]
    assert factors == sorted(factors) and factors[0] == 0.0


def test_office_classes_hierarchy_and_occurrence(office) -> None:
    assert office.class_names == OFFICE
    assert office.primitive_kind == "planarPatch"
    top = office.resolve_class("TableTop")
    assert top.parents == ("https://w3id.org/kbrec/ontologies/office#Furniture",)
    assert top.occurrence_probability == 0.9
    assert office.resolve_class("Wall").max_instances == 3
    assert (office.context_range, office.scene_extent, office.contact_tolerance) == (1.0, 4.0, 0.1)
    assert {c.name for c in office.classes if not c.recognisable} == {"Object", "Building", "Furniture", "Device"}


def test_office_typical_values_and_sigmas(office) -> None:
    top = office.typical_values_of(office.resolve_class("TableTop").iri)
    height = top[K + "hasCentroidHeight"]
    assert height.mean == 0.74 and height.variability == K + "low"
    assert height.std == pytest.approx(0.15 * 1.0)  # low deviation factor x 1 m deviation scale
    area = top[K + "hasArea"]
    assert area.mean == 1.0 and area.std == pytest.approx(0.75)  # high variability: sigma = 0.75 m2 as published
    assert set(top) == {K + p for p in ("hasArea", "hasCentroidHeight", "hasElongation", "hasOrientation")}


def test_office_relations(office) -> None:
    rels = {(r.subject_iri.rsplit("#")[1], r.property_name, r.object_iri.rsplit("#")[1]): r.probability for r in office.relations}
    assert rels[("TableTop", "isNearTo", "ComputerScreen")] == 0.9
    assert rels[("ComputerScreen", "isOn", "TableTop")] == 0.9
    assert rels[("TableTop", "isNearTo", "ChairSeat")] == 0.75
    assert rels[("TableSide", "isUnder", "TableTop")] == 0.9


def test_office_features_and_published_configurations(office) -> None:
    by_notation = {f.notation: f for f in office.features}
    assert sorted(by_notation) == ["i1", "i2", "i3", "i4", "i5", "l1", "l2", "l3", "l4"]
    assert by_notation["l1"].computation == K + "centroidHeight" and by_notation["i2"].kind == "pairwise"
    notations = {s.notation: [office.feature(i).notation for i in s.features] for s in office.feature_sets}
    unary = ["l1", "l2", "l3", "l4"]
    assert notations == {"#1": unary, "#2": unary + ["i1", "i2", "i3"], "#3": unary + ["i1", "i2", "i3", "i4"],
                         "#4": unary + ["i1", "i2", "i3", "i4", "i5"]}
    assert office.feature_set().notation == "#2"
    assert office.feature_set("featureSet4").notation == "#4"
    with pytest.raises(KeyError, match="No feature set '#9'.*known: #1"):
        office.feature_set("#9")


def test_home_domain(home) -> None:
    assert home.class_names == HOME and home.primitive_kind == "orientedBox"
    measured = {f.name for f in home.features if f.measured}
    assert measured == {"planarity", "colorHueVariation"}
    planarity = home.feature("planarity")
    assert planarity.property_iri == K + "hasPlanarity" and planarity.computation is None
    unary = {f.name for f in home.features if f.kind == "unary"}
    assert unary == {"orientation", "planarity", "volume", "biggestArea", "centroidHeight", "colorHueVariation", "elongation"}
    pairwise = {f.name for f in home.features if f.kind == "pairwise"}
    assert pairwise == {"principalDirectionDifference", "verticalCentroidDistance", "volumeRatio", "connectivity"}
    assert len(home.typical_values) == 20 * 7


def test_tabletop_domain(tabletop) -> None:
    assert tabletop.class_names == TABLETOP
    assert tabletop.support_class is not None and tabletop.support_class.name == "Table"
    assert not tabletop.support_class.recognisable
    assert tabletop.scene_extent is None and tabletop.contact_tolerance == 0.01
    rels = {(r.subject_iri.rsplit("#")[1], r.property_name, r.object_iri.rsplit("#")[1]) for r in tabletop.relations}
    assert {("Fork", "isLeftOf", "Plate"), ("Knife", "isRightOf", "Plate"), ("Spoon", "isRightOf", "Plate")} <= rels
    unary = [tabletop.feature(i).name for i in tabletop.feature_set().features if tabletop.feature(i).kind == "unary"]
    assert unary == ["volume", "horizontalArea", "verticalArea", "horizontalElongation", "verticalElongation",
                     "distanceFromSupportCentre", "distanceFromSupportBorder"]
    assert tabletop.feature_set().notation == "#3" and len(tabletop.feature_set().features) == 15  # the diner's sides
    assert len(tabletop.feature_set("#2").features) == 13  # the published set
    table = tabletop.typical_values_of(tabletop.support_class.iri)
    assert table[K + "hasCentroidHeight"].mean == 0.75


def test_resolve_class_suggests_close_names(office) -> None:
    assert office.resolve_class("table top").name == "TableTop"
    with pytest.raises(KeyError, match="did you mean TableTop"):
        office.resolve_class("TabelTop")


@pytest.mark.parametrize("name", ["office", "home", "tabletop"])
def test_model_serialises_to_json_and_describes(name: str) -> None:
    model = load_domain(name)
    data = json.loads(json.dumps(model.to_dict()))
    assert data["recognisable_classes"] == list(model.class_names)
    text = describe(model)
    assert f"Domain {name}" in text and "Feature sets:" in text


def test_model_is_immutable(office) -> None:
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        office.context_range = 2.0  # type: ignore[misc]
