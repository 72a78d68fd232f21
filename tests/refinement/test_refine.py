"""kbrec refine: typical values, relations and occurrences fitted to labelled scenes, written as a reviewable ontology.

The labelled data are synthetic home scenes whose walls a "sensor" measures its own way (planarity about 0.3, where
the ontology says 0.95): refinement must find that, leave what the data do not show alone, and write a file that
validates and loads back.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rdflib import Graph, Literal, URIRef
from rdflib.namespace import OWL, RDF

from kbrec import load_domain
from kbrec._resources import ontologies_dir
from kbrec.cli import main
from kbrec.domain import local_name
from kbrec.refinement import estimate_refinement, refined_graph, write_refined
from kbrec.refinement._statistics import conflict_weight, pool_normal, pool_probability, robust_location_spread
from kbrec.scenes import make_header, write_scenes
from kbrec.synth import SceneGenerator, generate_scenes

K = "https://w3id.org/kbrec/ontologies/core#"
PROV = "http://www.w3.org/ns/prov#"


@pytest.fixture(scope="module")
def home():
    return load_domain("home")


@pytest.fixture(scope="module")
def sensor_scenes(home):
    """60 synthetic home scenes in which every wall's planarity reads 0.3 +- 0.05 (the sensor's own definition)."""
    batch = generate_scenes(home, 60, random_state=3)
    rng = np.random.default_rng(0)
    planarity = batch.measured["planarity"].copy()
    walls = batch.labels == home.class_names.index("Wall")
    planarity[walls] = np.clip(rng.normal(0.3, 0.05, walls.sum()), 0, 1)
    return dataclasses.replace(batch, measured=batch.measured | {"planarity": planarity})


def _value(domain, cls: str, prop: str):
    return domain.typical_values_of(domain.resolve_class(cls).iri)[K + prop]


def test_statistics_pool_like_a_conjugate_update() -> None:
    assert pool_normal(1.0, 0.5, 10, 3.0, 0.1, 0) == (1.0, 0.5)
    few, _ = pool_normal(1.0, 0.5, 10, 3.0, 0.1, 4)
    many, spread = pool_normal(1.0, 0.5, 10, 3.0, 0.1, 300)
    assert 1.0 < few < 2.0 < many < 3.0 and spread < 0.5  # 4 samples move a little, 300 nearly all the way
    # pooling the same data twice equals pooling it once with twice its count
    m1, s1 = pool_normal(1.0, 0.5, 10, 3.0, 0.2, 20)
    assert np.allclose(pool_normal(m1, s1, 30, 3.0, 0.2, 20), pool_normal(1.0, 0.5, 10, 3.0, 0.2, 40))
    # an elicited value the data agree with keeps its weight; one they contradict counts for little
    assert conflict_weight(1.0, 0.5, 10, 1.2, 0.3) == 10
    assert conflict_weight(0.95, 0.05, 10, 0.3, 0.14) < 1.0
    p1 = pool_probability(0.25, 10, 8, 10)
    assert math.isclose(pool_probability(p1, 20, 8, 10), pool_probability(0.25, 10, 16, 20))
    centre, spread = robust_location_spread(np.r_[np.full(30, 2.0), 100.0])
    assert centre == 2.0 and 0 < spread < 10  # one outlier cannot move the median; MAD 0 falls back, not to 0


def test_refinement_finds_the_sensors_definition(home, sensor_scenes) -> None:
    r = estimate_refinement(home, sensor_scenes)
    wall = next(c for c in r.values if c.class_name == "Wall" and c.property_name == "hasPlanarity")
    assert wall.n == int((sensor_scenes.labels == home.class_names.index("Wall")).sum()) > 50
    # the data (0.3) contradict the ontology's 0.95 +- 0.05 by far: the elicited value counts for under one sample
    assert wall.old.mean == 0.95 and abs(wall.mean - 0.3) < 0.02 and wall.weight - wall.n < 1.0
    assert wall.shift > 5 and r.largest(1)[0] is wall
    # its distribution: the data's quantiles, averaged with the elicited distribution's by the weights
    levels = [p for p, _ in wall.quantiles]
    data = np.quantile(wall.values, levels, method="inverted_cdf")
    prior = wall.weight - wall.n
    assert np.allclose([q for _, q in wall.quantiles], (wall.n * data + prior * np.clip(
        0.95 + 0.05 * __import__("scipy").special.ndtri(levels), 0, 1)) / wall.weight, atol=0.02)
    # values the data agree with barely move: the centroid height of a wall sampled from the ontology itself
    height = next(c for c in r.values if c.class_name == "Wall" and c.property_name == "hasCentroidHeight")
    assert height.shift < 1.0


def test_zero_scenes_give_an_equal_ontology(home, tmp_path) -> None:
    empty = generate_scenes(home, 0)
    r = estimate_refinement(home, empty)
    assert (r.values, r.relations, r.occurrences, r.correlations, r.affinities) == ((), (), (), (), ())
    refined = load_domain(write_refined(r, tmp_path / "same.owl"))
    assert refined.typical_values == home.typical_values and refined.correlations == home.correlations == ()
    assert refined.relations == home.relations and refined.classes == home.classes
    assert refined.affinities == home.affinities == ()
    assert refined.version_iri != home.version_iri  # a new version, derived from the old one


def test_a_class_absent_from_the_data_is_untouched(home, sensor_scenes, tmp_path) -> None:
    bed = home.class_names.index("Bed")
    labels = np.where(sensor_scenes.labels == bed, -1, sensor_scenes.labels)
    r = estimate_refinement(home, dataclasses.replace(sensor_scenes, labels=labels))
    assert not [c for c in r.values if c.class_name == "Bed"]
    refined = load_domain(write_refined(r, tmp_path / "no-bed.owl"))
    iri = home.resolve_class("Bed").iri
    assert refined.typical_values_of(iri) == home.typical_values_of(iri)
    assert refined.resolve_class("Bed") == home.resolve_class("Bed")
    assert [x for x in refined.relations if x.subject_iri == iri] == [x for x in home.relations if x.subject_iri == iri]
    assert r.affinities and not [a for a in r.affinities if "Bed" in (a.first_name, a.second_name)]
    assert not [a for a in refined.affinities if iri in (a.first_iri, a.second_iri)]


def test_refining_twice_equals_once_with_twice_the_weight(home, sensor_scenes, tmp_path) -> None:
    """The rule: refining on D twice equals refining once on D counted twice. The pooling is exact (a refined value
    carries its weight, kbrec:weight); typical values agree within 1 % (the 4 significant digits written, and the
    quartiles of a few samples, which interpolate differently when each is counted twice); deviations and
    probabilities agree within the qualitative scale's fit tolerance (a refined value that fits a qualitative value
    is stored as that value)."""
    once = load_domain(write_refined(estimate_refinement(home, sensor_scenes), tmp_path / "once.owl"))
    twice = load_domain(write_refined(estimate_refinement(once, sensor_scenes), tmp_path / "twice.owl"))
    from kbrec.scenes import SceneBatch

    double = load_domain(write_refined(estimate_refinement(home, SceneBatch.concatenate([sensor_scenes, sensor_scenes])),
                                       tmp_path / "double.owl"))
    a = {(t.class_iri, t.property_iri): t for t in twice.typical_values}
    b = {(t.class_iri, t.property_iri): t for t in double.typical_values}
    assert a.keys() == b.keys()
    moved = 0
    for key, t in a.items():
        assert math.isclose(t.mean, b[key].mean, rel_tol=1e-2, abs_tol=1e-6), key
        assert b[key].std / 1.6 <= t.std <= b[key].std * 1.6 or abs(t.std - b[key].std) < 1e-3, key
        assert t.samples == b[key].samples
        assert (t.quantiles is None) == (b[key].quantiles is None), key
        if t.quantiles is not None:  # averaged alike: within 1 %, as the means (a conflict weight from interpolated quartiles)
            assert np.allclose([q for _, q in t.quantiles], [q for _, q in b[key].quantiles], rtol=1e-2, atol=1e-6), key
        moved += t.samples > 0
    assert moved > 50
    for x, y in zip(twice.relations, double.relations):
        assert abs(x.probability - y.probability) <= 0.11  # a refined probability within 0.05 of a level is stored as it
    # correlations pool exactly too (3 decimals written); a pair only one of them writes is one the other pooled
    # under the writing threshold (kbrec.refinement.CORRELATION_WRITTEN), so both are weak
    c = {(x.class_iri, x.first_iri, x.second_iri): x for x in twice.correlations}
    d = {(x.class_iri, x.first_iri, x.second_iri): x for x in double.correlations}
    assert len(c.keys() & d.keys()) > 10
    for key in c.keys() & d.keys():
        assert abs(c[key].coefficient - d[key].coefficient) < 2e-3 and c[key].samples == d[key].samples, key
    for key in c.keys() ^ d.keys():
        assert abs((c.get(key) or d[key]).coefficient) < 0.2, key
    # neighbour affinities: counts add (3 decimals written); a pair only one writes was near chance in the other
    e = {(x.first_iri, x.second_iri): x for x in twice.affinities}
    f = {(x.first_iri, x.second_iri): x for x in double.affinities}
    assert len(e.keys() & f.keys()) > 20
    for key in e.keys() & f.keys():
        assert abs(e[key].affinity - f[key].affinity) < 2e-3 and e[key].samples == f[key].samples, key
    for key in e.keys() ^ f.keys():
        assert abs((e.get(key) or f[key]).affinity) < 0.2, key


def test_neighbour_affinities_are_written_with_their_counts(home, sensor_scenes, tmp_path) -> None:
    """Each pair's log ratio of observed to expected context edges, pooled with chance worth one expected edge, on
    the first class of the pair with its edges observed and the weight it carries forward; read back the same."""
    from kbrec.features import FeatureExtractor, expected_counts, neighbour_counts

    r = estimate_refinement(home, sensor_scenes)
    observed = neighbour_counts(FeatureExtractor(home).edges(sensor_scenes), sensor_scenes.labels, len(home.class_names))
    expected = expected_counts(observed)
    names = home.class_names
    assert len(r.affinities) > 20 and all(abs(a.affinity) >= 0.1 for a in r.affinities)
    for a in r.affinities:
        i, j = names.index(a.first_name), names.index(a.second_name)
        assert i <= j and a.observed == observed[i, j] and a.expected == pytest.approx(expected[i, j])
        assert a.affinity == pytest.approx(math.log((a.observed + 1) / (a.expected + 1)))
        assert a.weight == pytest.approx(a.expected + 1) and a.old is None
    out = write_refined(r, tmp_path / "affine.owl")
    refined = load_domain(out)
    matrix = refined.affinity_matrix()
    for a in r.affinities:
        assert matrix[names.index(a.first_name), names.index(a.second_name)] == pytest.approx(a.affinity, abs=5e-4)
    assert {x.samples for x in refined.affinities} == {a.samples for a in r.affinities}
    g = Graph().parse(out, format="xml")
    stated = list(g.subject_objects(URIRef(K + "neighbourAffinity")))
    assert len(stated) == len(r.affinities)
    # the graph features of the refined domain carry the matrix, for a CRF with cooccurrence='stated'
    assert np.allclose(FeatureExtractor(refined).transform(sensor_scenes).class_affinity, matrix)


def test_values_that_vary_together_are_found_and_drawn_together(home, tmp_path) -> None:
    """Walls whose planarity rises with their area (a sensor that fits big planes better): refinement writes the
    correlation on Wall, shrunk toward independence by the number of samples, and scenes of the refined ontology
    show it; pairs the data show independent are not written."""
    from scipy.stats import spearmanr

    batch = generate_scenes(home, 80, random_state=4)
    walls = batch.labels == home.class_names.index("Wall")
    p = batch.primitives
    sides = np.sort(p.extents, axis=1)
    area = sides[:, 2] * sides[:, 1]  # the biggest face
    rank = np.argsort(np.argsort(area[walls])) / walls.sum()
    planarity = batch.measured["planarity"].copy()
    planarity[walls] = 0.2 + 0.5 * rank + np.random.default_rng(1).normal(0, 0.03, walls.sum())
    batch = dataclasses.replace(batch, measured=batch.measured | {"planarity": planarity})
    r = estimate_refinement(home, batch)
    wall = [c for c in r.correlations if c.class_name == "Wall"]
    pair = next(c for c in wall if {local_name(c.first_iri), local_name(c.second_iri)} == {"hasBiggestArea", "hasPlanarity"})
    assert pair.data > 0.8 and pair.old == 0.0
    assert pair.coefficient == pytest.approx(pair.n * pair.data / (pair.n + 10))  # the prior: independence, 10 samples
    assert all(abs(c.coefficient) >= 0.1 for c in r.correlations)
    refined = load_domain(write_refined(r, tmp_path / "together.owl"))
    assert any(c.class_iri == pair.class_iri and c.coefficient == pytest.approx(pair.coefficient, abs=1e-3)
               for c in refined.correlations)
    again = generate_scenes(refined, 300, random_state=5)
    mine = again.labels == home.class_names.index("Wall")
    e = np.sort(again.primitives.extents[mine], axis=1)
    assert spearmanr(e[:, 2] * e[:, 1], again.measured["planarity"][mine]).statistic > 0.6


def test_the_file_is_reviewable_with_provenance(home, sensor_scenes, tmp_path) -> None:
    data = tmp_path / "labelled.jsonl"
    write_scenes(data, [sensor_scenes], make_header(home.ontology_iri, home.class_names))
    shipped = ontologies_dir() / "home.owl"
    before = hashlib.sha256(shipped.read_bytes()).hexdigest()
    out = tmp_path / "refined" / "home-refined.owl"
    out.parent.mkdir()
    assert main(["refine", "home", "--scenes", str(data), "-o", str(out), "--report", str(tmp_path / "report")]) == 0
    assert hashlib.sha256(shipped.read_bytes()).hexdigest() == before  # the shipped ontology is never changed
    g = Graph().parse(out, format="xml")
    onto = URIRef(home.ontology_iri)
    assert (onto, RDF.type, OWL.Ontology) in g
    assert (onto, OWL.imports, URIRef("https://w3id.org/kbrec/ontologies/core")) in g
    derived = set(g.objects(onto, URIRef(PROV + "wasDerivedFrom")))
    assert URIRef(home.version_iri) in derived and URIRef(data.resolve().as_uri()) in derived
    assert len(set(g.subjects(URIRef(K + "sampleCount"), None))) > 50
    previous = {str(v) for v in g.objects(None, URIRef(K + "previousValue"))}
    assert any(v.startswith("0.95 (kbrec:veryLow") for v in previous)
    assert (None, URIRef(K + "standardDeviation"), None) in g or (None, URIRef(K + "geometricStandardDeviation"), None) in g
    # the same class and property IRIs as the original, no new classes
    original = Graph().parse(shipped, format="xml")
    assert set(g.subjects(RDF.type, OWL.Class)) - set(original.subjects(RDF.type, OWL.Class)) == set()
    refined = load_domain(out)
    assert abs(_value(refined, "Wall", "hasPlanarity").mean - 0.3) < 0.1
    report = json.loads((tmp_path / "report" / "refinement.json").read_text())
    assert report["typical_values"][0]["class"] == "Wall" and report["typical_values"][0]["property"] == "hasPlanarity"
    assert "| Wall | hasPlanarity |" in (tmp_path / "report" / "refinement.md").read_text()
    strengths = [abs(c["new"]) for c in report["correlations"]]
    assert strengths == sorted(strengths, reverse=True) and len(strengths) == len(refined.correlations)
    assert "## Values that vary together" in (tmp_path / "report" / "refinement.md").read_text()
    affinities = [abs(a["new"]) for a in report["neighbour_affinities"]]
    assert affinities == sorted(affinities, reverse=True) and len(affinities) == len(refined.affinities)
    assert "## Neighbour affinities" in (tmp_path / "report" / "refinement.md").read_text()
    assert (tmp_path / "report" / "Wall.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "report" / "affinities.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_owlready2_reads_the_refined_file(home, sensor_scenes, tmp_path) -> None:
    import owlready2

    out = write_refined(estimate_refinement(home, sensor_scenes), tmp_path / "home-refined.owl")
    world = owlready2.World()
    owlready2.onto_path.append(str(ontologies_dir()))  # where owlready2 finds the imported core.owl
    try:
        onto = world.get_ontology(out.resolve().as_uri()).load()
    finally:
        owlready2.onto_path.remove(str(ontologies_dir()))
    wall = world.search_one(iri=home.resolve_class("Wall").iri)
    assert wall is not None and onto.imported_ontologies
    assert any("hasPlanarity" in str(r) for r in wall.is_a)


def test_the_refined_file_validates(home, sensor_scenes, tmp_path) -> None:
    from kbrec.validation import validate

    out = write_refined(estimate_refinement(home, sensor_scenes), tmp_path / "home-refined.owl")
    result = validate(out, reasoner="owlrl")
    assert result.conforms, result.format()
    assert result.domain is not None and result.domain.version_iri != home.version_iri


def test_bad_scene_files_give_a_clear_error_and_write_nothing(home, tmp_path, capsys) -> None:
    out = tmp_path / "never.owl"
    garbage = tmp_path / "garbage.jsonl"
    garbage.write_text("this is not a scene file\n")
    assert main(["refine", "home", "--scenes", str(garbage), "-o", str(out)]) == 2
    assert "garbage.jsonl" in capsys.readouterr().err and not out.exists()
    wrong = tmp_path / "wrong-labels.jsonl"
    batch = generate_scenes(home, 2, random_state=0)
    write_scenes(wrong, [batch], make_header(home.ontology_iri, home.class_names))
    text = wrong.read_text().replace('"label":"Wall"', '"label":"Giraffe"')
    assert "Giraffe" in text
    wrong.write_text(text)
    assert main(["refine", "home", "--scenes", str(wrong), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Giraffe" in err and "Traceback" not in err and not out.exists()
    assert main(["refine", "home", "--scenes", str(wrong), "-o", str(ontologies_dir() / "home.owl")]) == 2


def test_an_exact_geometric_deviation_is_sampled_log_normally(home, sensor_scenes, tmp_path) -> None:
    r = estimate_refinement(home, sensor_scenes)
    g = refined_graph(r)
    # write a wide geometric deviation on the walls' biggest area, by hand as a reviewer would in Protégé, deleting
    # the quantiles that would otherwise define the draws
    wall, prop = URIRef(home.resolve_class("Wall").iri), URIRef(K + "hasBiggestArea")
    for axiom in g.subjects(OWL.annotatedSource, wall):
        target = g.value(axiom, OWL.annotatedTarget)
        if target is not None and (target, OWL.onProperty, prop) in g:
            assert (axiom, URIRef(K + "quantiles"), None) in g
            g.remove((axiom, URIRef(K + "quantiles"), None))
            g.set((axiom, URIRef(K + "geometricStandardDeviation"), Literal("2.0", datatype=URIRef("http://www.w3.org/2001/XMLSchema#decimal"))))
    path = tmp_path / "gsd.owl"
    g.serialize(path, format="xml")
    (tmp_path / "catalog-v001.xml").write_text((ontologies_dir() / "catalog-v001.xml").read_text().replace(
        'uri="core.owl"', f'uri="{(ontologies_dir() / "core.owl").as_uri()}"'))
    domain = load_domain(path)
    value = _value(domain, "Wall", "hasBiggestArea")
    assert math.isclose(value.log_std, math.log(2.0))
    batch = SceneGenerator(domain, random_state=1).sample(3000)
    from kbrec.features import FeatureContext, unary_values

    area = unary_values(batch, (domain.feature("biggestArea"),), FeatureContext(batch.primitives, batch.scene_of, batch.supports, 0.02))[:, 0]
    logs = np.log(area[batch.labels == domain.class_names.index("Wall")])
    assert abs(np.median(logs) - math.log(value.mean)) < 0.1
    assert abs(np.std(logs) - math.log(2.0)) < 0.1
    assert local_name(value.variability)  # the qualitative variability stays beside the exact deviation


@pytest.mark.parametrize("name", ["office", "home", "tabletop"])
def test_refining_on_the_domains_own_scenes_moves_little(name: str) -> None:
    """Scenes sampled from an ontology measure its typical values back: refining on them moves none far. (This
    found that home's thick boxes, thickness clipped to their width, had their orientation measured on another face.)
    What still moves are values the boxes cannot honour all at once, such as a chair's or a toilet's volume above its
    biggest face times its width (which, contradicting the stated value, counts it for less)."""
    domain = load_domain(name)
    r = estimate_refinement(domain, generate_scenes(domain, 300, random_state=3))
    assert len(r.values) > 20
    assert max(c.shift for c in r.values if c.property_name != "hasSize") < 3.0
    assert max(c.shift for c in r.values) < 4.0
    assert max(c.shift for c in r.values if c.property_name in ("hasOrientation", "hasPlanarity", "hasColorVariation",
                                                               "hasElongation", "hasLength", "hasWidth", "hasHeight")) < 1.0


@pytest.mark.slow
def test_the_protocol_commands_print_the_real_trained_crf_beside(home, sensor_scenes, tmp_path, capsys) -> None:
    """``kbrec eval ONTOLOGY --refine-on DEV --scenes TEST`` and ``kbrec cv --refine``: refine, synthesise, train,
    test, with the CRF trained on the same real objects beside (small sizes: the README quotes the real figures)."""
    from kbrec.scenes import SceneBatch

    dev, test = tmp_path / "dev.jsonl", tmp_path / "test.jsonl"
    header = make_header(home.ontology_iri, home.class_names)
    write_scenes(dev, [SceneBatch.concatenate([sensor_scenes], select=list(range(40)))], header)
    write_scenes(test, [SceneBatch.concatenate([sensor_scenes], select=list(range(40, 60)))], header)
    assert main(["eval", "home", "--refine-on", str(dev), "--train-synthetic", "80", "--scenes", str(test), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["protocol"] == "refine, synthesise, train, test on the file"
    (name, accuracy), = report["baselines"].items()
    assert "real objects" in name and 0.3 < accuracy <= 1.0 and report["micro_recall"] > 0.3
    assert main(["cv", "--scenes", str(dev), "--folds", "2", "--refine", "--train-synthetic", "60"]) == 0
    out = capsys.readouterr().out
    assert "kbrec CRF trained on the same folds' real objects" in out and "micro precision/recall" in out
    assert "stated co-occurrence at strength" in out  # --cooccurrence auto: the refined affinities, refitted


def test_auto_cooccurrence_is_stated_only_where_the_ontology_states_affinities(home) -> None:
    from kbrec.domain import NeighbourAffinity
    from kbrec.evaluation import resolve_cooccurrence

    refined = dataclasses.replace(home, affinities=(NeighbourAffinity(home.resolve_class("Bed").iri,
                                                                      home.resolve_class("Pillow").iri, 1.0),))
    assert resolve_cooccurrence({"cooccurrence": "auto"}, refined)["cooccurrence"] == "stated"
    assert resolve_cooccurrence({"cooccurrence": "auto"}, home)["cooccurrence"] == "learned"
    assert resolve_cooccurrence({"cooccurrence": "auto", "training": "joint"}, refined)["cooccurrence"] == "learned"
    assert resolve_cooccurrence({"cooccurrence": "learned"}, refined)["cooccurrence"] == "learned"


@pytest.mark.slow
def test_train_calibrates_a_synthetic_model_on_labelled_scenes(home, sensor_scenes, tmp_path, capsys) -> None:
    """``kbrec train ONTOLOGY --calibrate-on LABELLED``: the model's temperature is refitted on the labelled scenes
    and saved so; a recogniser without one is refused."""
    from kbrec.recognizers import load_model

    dev = tmp_path / "dev.jsonl"
    write_scenes(dev, [sensor_scenes], make_header(home.ontology_iri, home.class_names))
    model = tmp_path / "model.npz"
    assert main(["train", "home", "-n", "80", "--calibrate-on", str(dev), "-o", str(model)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "labelled objects" in x)
    first, second = line.split("->")  # "temperature a -> b, refitted on ..."
    before, after = float(first.split()[-1]), float(second.split()[0].rstrip(","))
    assert abs(after - before) > 0.05  # the sensor's scenes are not the synthetic ones: the temperature moves
    assert load_model(model, domain=home).temperature_ == pytest.approx(after, abs=0.005)
    assert main(["train", "home", "-n", "80", "--recognizer", "local", "--calibrate-on", str(dev),
                 "-o", str(tmp_path / "local.npz")]) == 2
    assert "does not apply" in capsys.readouterr().err and not (tmp_path / "local.npz").exists()


@pytest.mark.slow
def test_a_stated_co_occurrence_trains_from_the_refined_ontology_and_calibrates_on_labelled_scenes(home, sensor_scenes, tmp_path, capsys) -> None:
    """``kbrec train REFINED --cooccurrence stated --calibrate-on LABELLED``: the refined ontology's affinities are
    the model's co-occurrence bias, at the strength the labelled scenes choose; an ontology that states none is
    refused with what to do, and no model file is written."""
    from kbrec.recognizers import load_model

    dev = tmp_path / "dev.jsonl"
    write_scenes(dev, [sensor_scenes], make_header(home.ontology_iri, home.class_names))
    refined_path = write_refined(estimate_refinement(home, sensor_scenes), tmp_path / "refined.owl")
    refined = load_domain(refined_path)
    model = tmp_path / "stated.npz"
    assert main(["train", str(refined_path), "-n", "80", "--cooccurrence", "stated", "--calibrate-on", str(dev),
                 "-o", str(model)]) == 0
    assert "stated co-occurrence at strength" in capsys.readouterr().out
    crf = load_model(model, domain=refined)
    assert crf.cooccurrence == "stated" and np.allclose(crf.affinity_, refined.affinity_matrix())
    assert np.allclose(crf.pairwise_bias_ + crf.pairwise_bias_.T, crf.affinity_strength_ * crf.affinity_)
    assert main(["train", "home", "-n", "20", "--cooccurrence", "stated", "-o", str(tmp_path / "none.npz")]) == 2
    assert "kbrec:neighbourAffinity" in capsys.readouterr().err and not (tmp_path / "none.npz").exists()
    assert main(["train", str(refined_path), "-n", "20", "--group-by", "room", "-o", str(tmp_path / "g.npz")]) == 2
    assert "give --calibrate-on" in capsys.readouterr().err and not (tmp_path / "g.npz").exists()
    assert main(["train", str(refined_path), "-n", "40", "-o", str(tmp_path / "auto.npz")]) == 0  # no labelled scenes
    assert load_model(tmp_path / "auto.npz", domain=refined).cooccurrence == "learned"
