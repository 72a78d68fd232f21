"""Write-back into the embedded store: individuals, named graphs, atomic replacement, validation, queries,
injection-safe bindings, OWL export that HermiT finds consistent."""

from __future__ import annotations

import dataclasses

import pytest
from rdflib import OWL, RDF, Graph, URIRef

from kbrec import load_domain
from kbrec._resources import shipped_ontology
from kbrec.anchoring import Detections, World, train_crf, train_matcher
from kbrec.geometry import Camera
from kbrec.kb import check_consistency, load_ontology
from kbrec.synth import SceneGenerator
from kbrec.writeback import WorldStore, WriteBackError, WriteContext, export_owl

from ..conftest import requires_java

K = "https://w3id.org/kbrec/ontologies/core#"
T = "https://w3id.org/kbrec/ontologies/tabletop#"
PREFIX = f"PREFIX kbrec: <{K}>\n"


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


@pytest.fixture(scope="module")
def world(tabletop):
    batch = SceneGenerator(tabletop, random_state=5).sample(1)
    w = World(tabletop, train_crf(tabletop, n_scenes=200, random_state=0), matcher=train_matcher(tabletop, n_scenes=50))
    w.observe(Detections.from_scene(batch), Camera((1.5, 0, 1.3), (0, 0, 0.75)), timestamp=3.0)
    return w


def test_anchors_become_typed_individuals_with_distribution_geometry_and_relations(tabletop, world) -> None:
    store = WorldStore()
    ctx = WriteContext(world="cafe", robot="waiter1")
    report = store.write(world.anchors(), tabletop, ctx, support=world.support)
    assert report.shacl and report.anchors == len(world)
    rows = store.query(PREFIX + "SELECT ?a ?cls ?p WHERE { ?a a kbrec:Anchor , ?cls ; kbrec:recognitionProbability ?p . "
                       "FILTER(STRSTARTS(STR(?cls), 'https://w3id.org/kbrec/ontologies/tabletop#')) }")
    known = [a for a in world.anchors() if not a.unknown]
    assert len(rows) == len(known) and len(known) >= 0.8 * len(world)  # the unknown ones carry no domain class
    unknown = store.query(PREFIX + "SELECT ?a WHERE { ?a a kbrec:UnknownObject }")
    assert {r["a"].rsplit("/", 1)[1] for r in unknown} == {a.id for a in world.anchors() if a.unknown}
    by_id = {a.id: a for a in world.anchors()}
    for row in rows:
        anchor = by_id[row["a"].rsplit("/", 1)[1]]
        assert row["cls"] == T + anchor.class_name and abs(row["p"] - anchor.probability) < 1e-9
    dist = store.query(PREFIX + "SELECT ?a (SUM(?p) AS ?total) WHERE { ?a kbrec:hasClassProbability [ kbrec:probability ?p ] } GROUP BY ?a")
    assert all(0.97 <= r["total"] <= 1.0 + 1e-9 for r in dist)
    near = store.query(PREFIX + "SELECT (COUNT(*) AS ?n) WHERE { ?a kbrec:isNearTo ?b }")[0]["n"]
    assert near > 0
    graphs = {g.value for g in store.store.named_graphs()}
    assert graphs == {"https://w3id.org/kbrec/world/cafe/graph/waiter1"}
    blank = store.query("SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o FILTER(isBlank(?s) || isBlank(?o)) }")[0]["n"]
    assert blank == 0


def test_a_second_write_replaces_the_robots_world_and_leaves_others(tabletop, world) -> None:
    store = WorldStore()
    anchors = world.anchors()
    store.write(anchors, tabletop, WriteContext(robot="r1"))
    store.write(anchors[:3], tabletop, WriteContext(robot="r2"))
    store.write(anchors[:5], tabletop, WriteContext(robot="r1"))
    count = PREFIX + "SELECT (COUNT(?a) AS ?n) WHERE { GRAPH ?g { ?a a kbrec:Anchor } } GROUP BY ?g ORDER BY ?n"
    assert [r["n"] for r in store.query(count)] == [3, 5]


def test_whole_replacements_in_place_and_into_a_fresh_store_keep_the_other_graphs(tmp_path, tabletop, world) -> None:
    """A whole replacement of a graph that is most of the store swaps in a fresh Oxigraph store holding the other
    graphs; of a small graph, it clears and loads in place. Either way the others stay, also after a restart."""
    anchors = world.anchors()
    store = WorldStore(tmp_path / "kb")
    for robot in ("r1", "r2", "r3"):
        store.write(anchors, tabletop, WriteContext(robot=robot))
    small = [dataclasses.replace(a, id=f"{a.id}-s") for a in anchors[:2]]
    big = [dataclasses.replace(a, id=f"{a.id}-b{k}") for k in range(4) for a in anchors]
    before = store.store
    store.write(small, tabletop, WriteContext(robot="r2"))  # renamed: whole, in place (the others are larger)
    assert store.store is before
    store.write(big, tabletop, WriteContext(robot="r3"))  # whole, and most of the store: a fresh store
    assert store.store is not before

    def assert_holds_what_was_written(s: WorldStore) -> None:
        for robot, written in {"r1": anchors, "r2": small, "r3": big}.items():
            fresh = WorldStore()
            fresh.write(written, tabletop, WriteContext(robot=robot))
            graph = WriteContext(robot=robot).graph.value
            assert _triples(s, graph) == _triples(fresh, graph), robot

    assert_holds_what_was_written(store)
    store.close()
    assert_holds_what_was_written(WorldStore(tmp_path / "kb"))


def test_a_fresh_store_keeps_a_blank_node_that_two_graphs_share(tabletop, world) -> None:
    store = WorldStore()
    store._update("INSERT DATA { GRAPH <urn:a> { _:b <urn:p> 1 } GRAPH <urn:b> { _:b <urn:p> 2 } }")
    before = store.store
    store.write(world.anchors(), tabletop)  # most of the store: swapped into a fresh one
    assert store.store is not before
    shared = "SELECT ?x WHERE { GRAPH <urn:a> { ?x <urn:p> 1 } GRAPH <urn:b> { ?x <urn:p> 2 } }"
    assert len(store.query(shared)) == 1


def test_the_support_is_an_individual_and_what_stands_on_it_is_on_it(tabletop, world) -> None:
    from kbrec.writeback import support_iri

    store = WorldStore()
    ctx = WriteContext(world="cafe", robot="waiter1")
    store.write(world.anchors(), tabletop, ctx, support=world.support)
    table = support_iri(ctx).value
    assert store.query("ASK { ?t a ?cls }", t=table, cls=T + "Table") == [{"ask": True}]
    on_table = {r["a"].rsplit("/", 1)[1] for r in store.query(PREFIX + "SELECT ?a ?t WHERE { ?a kbrec:isOn ?t }", t=table)}
    standing = {a.id for a in world.anchors() if abs(a.centroid[2] - 0.5 * a.extents[2] - world.support.centre[0, 2]) < 0.02}
    assert on_table and on_table <= {a.id for a in world.anchors()}
    assert len(on_table & standing) >= 0.8 * len(standing)  # bottom at the table height and over its polygon
    plain = WorldStore()  # without a support there is no table individual
    plain.write(world.anchors(), tabletop, ctx)
    assert plain.query("ASK { ?t a ?cls }", t=table, cls=T + "Table") == [{"ask": False}]


def _triples(store: WorldStore, graph: str) -> set[tuple[str, str, str]]:
    return {(str(s), str(p), str(o)) for s, p, o in store.graph(graph)}


@pytest.mark.parametrize("renamed", [False, True])
def test_incremental_and_full_rewrites_leave_exactly_what_a_fresh_write_would(tmp_path, tabletop, world, renamed) -> None:
    """The store writes an empty graph by loading, a small change as a difference and a large one whole; whichever
    it picks, the graph must end up equal to a fresh write of the new anchors (also after a restart)."""
    anchors = world.anchors()
    later = [dataclasses.replace(anchors[0], centroid=(anchors[0].centroid[0] + 0.01, *anchors[0].centroid[1:]),
                                 last_seen=9.0)] + anchors[1:-1]  # one moved and seen again, the last one retired
    if renamed:  # every anchor new: the difference is larger than the new world
        later = [dataclasses.replace(a, id=f"{a.id}-b") for a in later]
    ctx = WriteContext(robot="r1")
    store = WorldStore(tmp_path / "kb")
    first = store.write(anchors, tabletop, ctx, support=world.support)
    assert first.changed == first.quads
    second = store.write(later, tabletop, ctx, support=world.support)
    assert (second.changed < second.quads) != renamed
    fresh = WorldStore()
    fresh.write(later, tabletop, ctx, support=world.support)
    assert _triples(store, ctx.graph.value) == _triples(fresh, ctx.graph.value)
    del store
    reopened = WorldStore(tmp_path / "kb")  # knows nothing of what it wrote before: replaces the graph whole
    third = reopened.write(anchors, tabletop, ctx, support=world.support)
    assert third.changed == second.quads + third.quads  # all it found removed, all of the new world added
    fresh = WorldStore()
    fresh.write(anchors, tabletop, ctx, support=world.support)
    assert _triples(reopened, ctx.graph.value) == _triples(fresh, ctx.graph.value)


def test_invalid_anchors_are_refused_and_nothing_is_written(tabletop, world) -> None:
    store = WorldStore()
    good = world.anchors()
    store.write(good, tabletop)
    before = len(store)
    bad = dataclasses.replace(good[0], centroid=(float("nan"), 0.0, 0.7))
    with pytest.raises(WriteBackError, match=f"anchor {good[0].id}: centroid is not finite; nothing was written|centroid is not finite"):
        store.write([bad] + good[1:], tabletop)
    evil = dataclasses.replace(good[1], id="x> <http://evil> <y")
    with pytest.raises(WriteBackError, match="may only hold letters"):
        store.write([evil], tabletop)
    early = dataclasses.replace(good[2], first_seen=10.0, last_seen=2.0)
    with pytest.raises(WriteBackError, match="last seen before it was first seen"):
        store.write([early], tabletop)
    assert len(store) == before


def test_shapes_catch_what_the_fast_checks_do_not_see(tabletop, world, monkeypatch) -> None:
    from kbrec.writeback import _store

    monkeypatch.setattr(_store, "check_anchors", lambda anchors: [])  # let an out-of-range value reach SHACL
    store = WorldStore()
    bad = dataclasses.replace(world.anchors()[0], probability=1.7)
    with pytest.raises(WriteBackError, match="violate shapes/writeback.ttl"):
        store.write([bad], tabletop)
    assert len(store) == 0


def test_bound_values_cannot_inject_sparql(tabletop, world) -> None:
    store = WorldStore()
    store.write(world.anchors(), tabletop)
    query = PREFIX + "SELECT ?a WHERE { ?a a ?cls }"
    assert store.query(query, cls=T + "Plate")
    assert store.query(query, cls='Plate" } ; DROP ALL ; SELECT * { ?s ?p "') == []  # a literal, matching nothing
    from kbrec._errors import KbrecError

    with pytest.raises(KbrecError, match="not a valid IRI"):
        store.query(query, cls="http://x> } DROP ALL {")
    assert len(store) > 0


def test_bindings_constrain_projected_unprojected_and_aggregated_variables_alike(tabletop, world) -> None:
    store = WorldStore()
    store.write(world.anchors(), tabletop)
    store.add_ontology(tabletop)
    cls = max({a.class_name for a in world.anchors()}, key=lambda c: sum(a.class_name == c for a in world.anchors()))
    expected = sorted(a.id for a in world.anchors() if a.class_name == cls)
    pattern = "{ ?a a kbrec:Anchor , ?type . ?type rdfs:subClassOf* ?cls }"
    rdfs = "PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>\n"
    projected = store.query(PREFIX + rdfs + f"SELECT ?a ?cls WHERE {pattern}", cls=T + cls)  # substituted
    hidden = store.query(PREFIX + rdfs + f"SELECT ?a WHERE {pattern}", cls=T + cls)  # VALUES in the group
    count = store.query(PREFIX + rdfs + f"SELECT (COUNT(DISTINCT ?a) AS ?n) WHERE {pattern}", cls=T + cls)
    assert sorted({r["a"].rsplit("/", 1)[1] for r in projected}) == expected
    assert sorted({r["a"].rsplit("/", 1)[1] for r in hidden}) == expected
    assert count == [{"n": len(expected)}]  # bound before the count, not joined after it
    other = min({a.class_name for a in world.anchors()}, key=lambda c: sum(a.class_name == c for a in world.anchors()))
    again = store.query(PREFIX + rdfs + f"SELECT ?a WHERE {pattern}", cls=T + other)  # the refusal remembered
    assert sorted(r["a"].rsplit("/", 1)[1] for r in again) == sorted(a.id for a in world.anchors()
                                                                     if a.class_name == other)


def test_the_on_disk_store_survives_a_restart(tmp_path, tabletop, world) -> None:
    store = WorldStore(tmp_path / "kb")
    store.write(world.anchors(), tabletop)
    n = len(store)
    del store
    again = WorldStore(tmp_path / "kb")
    assert len(again) == n


@requires_java
def test_the_exported_world_parses_and_hermit_finds_it_consistent(tmp_path, tabletop, world) -> None:
    store = WorldStore()
    store.write(world.anchors(), tabletop, support=world.support)
    path = export_owl(store, tabletop, tmp_path / "world.owl")
    g = Graph().parse(path, format="xml")
    ontologies = list(g.subjects(RDF.type, OWL.Ontology))
    assert len(ontologies) == 1 and (ontologies[0], OWL.imports, URIRef(tabletop.ontology_iri)) in g
    import owlready2

    w = owlready2.World()
    folder = shipped_ontology("tabletop").parent
    for name in ("core", "tabletop"):  # already in the world, so the export's import needs no download
        w.get_ontology((folder / f"{name}.owl").as_uri()).load()
    onto = w.get_ontology(path.as_uri()).load(only_local=True)
    assert len(list(onto.individuals())) >= len(world)
    result = check_consistency(load_ontology(shipped_ontology("tabletop")), reasoner="hermit", extra=g)
    assert result.consistent, result.messages


def test_written_anchors_are_also_owlrl_consistent(tabletop, world) -> None:
    store = WorldStore()
    store.write(world.anchors(), tabletop)
    from kbrec.writeback._store import _to_rdflib

    g = _to_rdflib(store.graph_quads(WriteContext().graph.value))
    result = check_consistency(load_ontology(shipped_ontology("tabletop")), reasoner="owlrl", extra=g)
    assert result.consistent


def test_with_the_ontology_in_the_store_queries_follow_the_class_hierarchy(tabletop, world) -> None:
    store = WorldStore()
    store.write(world.anchors(), tabletop)
    graph = store.add_ontology(tabletop)
    assert graph.endswith("/ontology/tabletop")
    query = PREFIX + ("PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>\n"
                      "SELECT DISTINCT ?a WHERE { ?a a kbrec:Anchor , ?t . ?t rdfs:subClassOf* ?cls }")
    tableware = {r["a"] for r in store.query(query, cls=T.replace("#", "#") + "Tableware")}
    expected = {a.id for a in world.anchors() if a.class_name in ("Plate", "Bowl")}
    assert {iri.rsplit("/", 1)[1] for iri in tableware} == expected
    store.add_ontology(tabletop)  # a second copy replaces the first
    assert len({r["a"] for r in store.query(query, cls=T + "Tableware")}) == len(expected)


def test_an_ontology_iri_cannot_inject_statements(tabletop, world) -> None:
    """Class IRIs come from a user's ontology: one that is not a valid IRI is refused, never written as text."""
    evil = dataclasses.replace(tabletop.classes[0], iri="http://x/a> <http://evil/p> <http://evil/o")
    domain = dataclasses.replace(tabletop, classes=(evil, *tabletop.classes[1:]))
    anchors = [dataclasses.replace(a, class_name=evil.name) for a in world.anchors()[:2]]
    store = WorldStore()
    with pytest.raises(WriteBackError, match="not a valid IRI"):
        store.write(anchors, domain)
    assert len(store) == 0


def test_rdflib_sees_the_same_store_without_a_copy(tabletop, world) -> None:
    store = WorldStore()
    ctx = WriteContext(robot="r1")
    store.write(world.anchors(), tabletop, ctx, support=world.support)
    dataset = store.rdflib()
    anchors = set(dataset.graph(URIRef(ctx.graph.value)).subjects(RDF.type, URIRef(K + "Anchor")))
    assert len(anchors) == len(world)
    store.write(world.anchors()[:2], tabletop, ctx, support=world.support)  # later writes show at once
    assert len(set(dataset.graph(URIRef(ctx.graph.value)).subjects(RDF.type, URIRef(K + "Anchor")))) == 2
    renamed = [dataclasses.replace(a, id=f"{a.id}-b") for a in world.anchors()]
    store.write(renamed, tabletop, ctx, support=world.support)  # whole, into a fresh Oxigraph store: still followed
    seen = set(dataset.graph(URIRef(ctx.graph.value)).subjects(RDF.type, URIRef(K + "Anchor")))
    assert {str(a).rsplit("/", 1)[1] for a in seen} == {a.id for a in renamed}


def test_readers_never_see_a_whole_graph_replacement_half_done(tabletop, world) -> None:
    """A full replacement is a clear and a load; a reader in another thread must see the old world or the new."""
    import threading

    base = world.anchors()
    n = len(base)
    versions = [[dataclasses.replace(a, id=f"{a.id}-v{k}") for a in base] for k in range(2)]  # nothing in common
    store = WorldStore()
    ctx = WriteContext(robot="r1")
    store.write(versions[0], tabletop, ctx, shacl=False)
    counts: list[int] = []
    done = threading.Event()

    def read() -> None:
        while not done.is_set():
            counts.append(store.query(PREFIX + "SELECT (COUNT(?a) AS ?n) WHERE { ?a a kbrec:Anchor }")[0]["n"])

    reader = threading.Thread(target=read)
    reader.start()
    for k in range(30):
        report = store.write(versions[(k + 1) % 2], tabletop, ctx, shacl=False)
        assert report.changed > report.quads  # the whole graph, not a difference
    done.set()
    reader.join()
    assert counts and set(counts) == {n}
