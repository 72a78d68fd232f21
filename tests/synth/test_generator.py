"""The generator matches the ontology in distribution, places relations so they hold, and is deterministic.

Statistical tolerances: with N draws of a Bernoulli(p) the estimate's standard error is sqrt(p(1-p)/N); for a mean
it is std/sqrt(n). Every check allows 4.5 standard errors (a false alarm about once in 150,000 checks with a fixed
seed, i.e. never, while a real bias of a few percent is caught). Standard deviations are checked to 5 % relative,
far more than their sampling error at these sample sizes (under 1 %).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import truncnorm

from kbrec import load_domain
from kbrec.features import FeatureExtractor
from kbrec.geometry import bounding_box_area, elongation, horizontal_extents, orientation_deg
from kbrec.synth import SceneGenerator, SynthesisError, generate_scenes, relation_holds

K = "https://w3id.org/kbrec/ontologies/core#"
Z = 4.5


@pytest.fixture(scope="module")
def office():
    return load_domain("office")


@pytest.fixture(scope="module")
def office_scenes(office):
    return SceneGenerator(office, random_state=7).sample_with_relations(20_000)


def theory(domain, class_name: str, prop: str) -> tuple[float, float]:
    """Mean and standard deviation of the truncated Gaussian the ontology defines for a typical value."""
    cls = domain.resolve_class(class_name)
    tv = domain.typical_values_of(cls.iri)[K + prop]
    info = next(p for p in domain.properties if p.iri == K + prop)
    lo = -np.inf if info.minimum is None else info.minimum
    hi = np.inf if info.maximum is None else info.maximum
    a, b = (lo - tv.mean) / tv.std, (hi - tv.mean) / tv.std
    dist = truncnorm(a, b, loc=tv.mean, scale=tv.std)
    return float(dist.mean()), float(dist.std())


def check_distribution(values: np.ndarray, mean: float, std: float) -> None:
    assert abs(values.mean() - mean) <= Z * std / np.sqrt(len(values)), (values.mean(), mean)
    assert values.std() == pytest.approx(std, rel=0.05)


def test_occurrence_and_instance_counts(office, office_scenes) -> None:
    batch, _ = office_scenes
    n = batch.n_scenes
    counts = np.zeros((n, len(office.class_names)), dtype=int)
    np.add.at(counts, (batch.scene_of, batch.labels), 1)
    for k, cls in enumerate(office.recognisable_classes):
        p = cls.occurrence_probability
        present = counts[:, k] > 0
        assert abs(present.mean() - p) <= Z * np.sqrt(p * (1 - p) / n), cls.name
        assert counts[:, k].max() <= cls.max_instances
        expected = 1 + (cls.max_instances - 1) * cls.repetition_probability
        given = counts[present, k]
        sd = np.sqrt((cls.max_instances - 1) * cls.repetition_probability * (1 - cls.repetition_probability))
        assert abs(given.mean() - expected) <= Z * max(sd, 1e-9) / np.sqrt(len(given)) + 1e-12, cls.name


@pytest.mark.parametrize("class_name", ["TableTop", "Wall", "ComputerScreen", "ChairSeat"])
def test_patch_shape_values_follow_the_ontology(office, office_scenes, class_name: str) -> None:
    batch, _ = office_scenes
    p = batch.primitives.take(np.flatnonzero(batch.labels == office.class_names.index(class_name)))
    check_distribution(bounding_box_area(p), *theory(office, class_name, "hasArea"))
    check_distribution(elongation(p), *theory(office, class_name, "hasElongation"))
    check_distribution(orientation_deg(p), *theory(office, class_name, "hasOrientation"))


def test_heights_of_objects_no_vertical_relation_constrains(office, office_scenes) -> None:
    batch, _ = office_scenes
    for name in ("ChairBackRest", "Wall"):
        z = batch.primitives.centroid[batch.labels == office.class_names.index(name), 2]
        check_distribution(z, *theory(office, name, "hasCentroidHeight"))


def test_relation_frequencies_and_geometry(office, office_scenes) -> None:
    batch, rel = office_scenes
    # How often "ComputerScreen isOn TableTop" was sampled among screens of scenes that have a table top.
    screens = np.flatnonzero(batch.labels == office.class_names.index("ComputerScreen"))
    has_top = np.zeros(batch.n_scenes, bool)
    has_top[batch.scene_of[batch.labels == office.class_names.index("TableTop")]] = True
    eligible = screens[has_top[batch.scene_of[screens]]]
    sampled = np.isin(eligible, rel.subject[(rel.name == "isOn")])
    p = 0.9
    assert abs(sampled.mean() - p) <= Z * np.sqrt(p * (1 - p) / len(eligible))
    holds = relation_holds(batch, rel.subject, rel.target, rel.kind, context_range=office.context_range,
                           contact_tolerance=office.contact_tolerance)
    # Relations that decided where an object stands must be true of the geometry: on/under always; near unless the
    # two objects' sampled heights alone put them further apart than the context range.
    for kind, floor in (("on", 1.0), ("under", 1.0), ("near", 0.95)):
        sel = (rel.kind == kind) & rel.placed
        assert sel.sum() > 100 and holds[sel].mean() >= floor, (kind, holds[sel].mean())


def test_tabletop_place_settings(tmp_path) -> None:
    tabletop = load_domain("tabletop")
    batch, rel = SceneGenerator(tabletop, random_state=3).sample_with_relations(3000)
    holds = relation_holds(batch, rel.subject, rel.target, rel.kind, context_range=tabletop.context_range,
                           contact_tolerance=tabletop.contact_tolerance)
    for kind in ("left", "right", "behind", "on"):
        sel = (rel.kind == kind) & rel.placed
        assert holds[sel].mean() >= 0.9, kind
    forks = batch.labels == tabletop.class_names.index("Fork")
    length, width, height = horizontal_extents(batch.primitives.take(np.flatnonzero(forks)))
    check_distribution(length, *theory(tabletop, "Fork", "hasLength"))
    check_distribution(height, *theory(tabletop, "Fork", "hasHeight"))
    g = FeatureExtractor(tabletop).transform(batch)
    col = g.unary_names.index("distanceFromSupportBorder")
    border = g.node_features[:, col]
    assert np.all(border > -1e-9)  # everything stands on the table
    plates = batch.labels == tabletop.class_names.index("Plate")
    assert np.median(border[plates]) == pytest.approx(0.16, abs=0.03)


def test_home_boxes_and_measured_features() -> None:
    home = load_domain("home")
    batch = SceneGenerator(home, random_state=5).sample(8000)
    beds = np.flatnonzero(batch.labels == home.class_names.index("Bed"))
    e = -np.sort(-batch.primitives.extents[beds], axis=1)
    check_distribution(e[:, 0] * e[:, 1], *theory(home, "Bed", "hasBiggestArea"))
    planarity = batch.measured["planarity"][beds]
    check_distribution(planarity, *theory(home, "Bed", "hasPlanarity"))
    assert np.all((batch.measured["colorHueVariation"] >= 0) & (batch.measured["colorHueVariation"] <= 1))


def test_deterministic_under_seed(office) -> None:
    a, b = generate_scenes(office, 300, random_state=11), generate_scenes(office, 300, random_state=11)
    c = generate_scenes(office, 300, random_state=12)
    assert np.array_equal(a.primitives.centroid, b.primitives.centroid) and np.array_equal(a.edges, b.edges)
    assert np.array_equal(a.labels, b.labels)
    assert a.primitives.centroid.shape != c.primitives.centroid.shape or not np.allclose(a.primitives.centroid, c.primitives.centroid)


def test_blocks_and_any_number_of_scenes(office) -> None:
    g = SceneGenerator(office, random_state=1, block_size=128)
    blocks = list(g.iter_blocks(300))
    assert [b.n_scenes for b in blocks] == [128, 128, 44]
    assert SceneGenerator(office, random_state=1).sample(0).n_scenes == 0
    with pytest.raises(ValueError, match="n_scenes must be a non-negative integer"):
        g.sample(-1)


def test_object_order_is_shuffled_within_scenes(office, office_scenes) -> None:
    batch, _ = office_scenes
    first = batch.labels[batch.node_ptr[:-1][np.diff(batch.node_ptr) > 1]]
    assert len(np.unique(first)) == len(office.class_names)


def test_user_ontology_synthesises(tmp_path) -> None:
    from ..domain.test_user_ontology import write_kitchen

    kitchen = load_domain(write_kitchen(tmp_path))
    with pytest.raises(SynthesisError, match="class Counter lacks typical value.*kbrec:hasBiggestArea, kbrec:hasSize"):
        SceneGenerator(kitchen, random_state=0).sample(10)


def test_user_ontology_with_sizes_synthesises_its_relations(tmp_path) -> None:
    from ..domain.test_user_ontology import write_kitchen

    kitchen = load_domain(write_kitchen(tmp_path, sizes=True))
    batch, rel = SceneGenerator(kitchen, random_state=0).sample_with_relations(500)
    assert set(batch.class_names) == {"Counter", "Kettle", "Toaster"}
    on = rel.kind == "on"
    assert on.sum() > 200
    holds = relation_holds(batch, rel.subject[on], rel.target[on], rel.kind[on], context_range=kitchen.context_range,
                           contact_tolerance=kitchen.contact_tolerance)
    assert holds.all()  # every sampled "Kettle isOn Counter" stands on the counter
