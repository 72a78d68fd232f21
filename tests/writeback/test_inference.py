"""A reasoner's entailments written next to the world: queryable at once, dropped by the world's next write, the
same relations from HermiT and owlrl, nothing written for an inconsistent world; ``kbrec reason`` on a store."""

from __future__ import annotations

import pytest

from kbrec import load_domain
from kbrec.cli import main
from kbrec.writeback import WorldStore, WriteContext, write_inferences

from ..conftest import requires_java
from .test_place_settings import TABLE, thing

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

K = "https://w3id.org/kbrec/ontologies/core#"
PREFIX = f"PREFIX kbrec: <{K}>\nPREFIX t: <https://w3id.org/kbrec/ontologies/tabletop#>\n"
COMPLETE = PREFIX + "SELECT ?a WHERE { ?a a t:CompletePlaceSetting }"


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


def settings(domain):
    """Two place settings on one table: the front one complete, the back one without its knife."""
    n = domain.class_names
    plate, cutlery = (0.26, 0.26, 0.025), (0.03, 0.19, 0.015)
    return [thing(0, "Plate", 0.0, -0.28, plate, n), thing(1, "Fork", -0.18, -0.28, cutlery, n),
            thing(2, "Knife", 0.18, -0.28, cutlery, n), thing(3, "Plate", 0.0, 0.28, plate, n),
            thing(4, "Fork", 0.18, 0.28, cutlery, n)]


def ids(rows) -> set[str]:
    return {r["a"].rsplit("/", 1)[1] for r in rows}


def test_entailments_are_queryable_and_the_next_write_drops_them(tabletop) -> None:
    store = WorldStore()
    anchors = settings(tabletop)
    store.write(anchors, tabletop, support=TABLE)
    assert store.query(COMPLETE) == []  # not asserted: only a reasoner can tell
    near = {(r["a"], r["b"]) for r in store.query(PREFIX + "SELECT ?a ?b WHERE { ?a kbrec:isNearTo ?b }")}
    assert not any((b, a) in near for a, b in near)  # written once per pair
    report = write_inferences(store, tabletop, reasoner="owlrl")
    assert report.result.consistent and report.types > 0 and report.relations > 0
    assert ids(store.query(COMPLETE)) == {"anchor-000000"}
    both = {(r["a"], r["b"]) for r in store.query(PREFIX + "SELECT ?a ?b WHERE { ?a kbrec:isNearTo ?b }")}
    assert both == near | {(b, a) for a, b in near}  # isNearTo is symmetric
    on = store.query(PREFIX + "SELECT ?a ?b WHERE { ?a kbrec:isOn ?b }")
    under = {(r["a"], r["b"]) for r in store.query(PREFIX + "SELECT ?a ?b WHERE { ?a kbrec:isUnder ?b }")}
    assert on and all((r["b"], r["a"]) in under for r in on)  # the inverse of isOn
    related = store.query(PREFIX + "SELECT (COUNT(*) AS ?n) WHERE { ?a kbrec:spatialRelation ?b }")[0]["n"]
    assert related >= len(both) + len(on)
    store.write(anchors[:4], tabletop, support=TABLE)  # the knife of the front setting is gone
    assert store.query(COMPLETE) == []
    assert {g.value for g in store.store.named_graphs()} == {WriteContext().graph.value}


@requires_java
def test_hermit_and_owlrl_entail_the_same_settings_and_relations(tabletop) -> None:
    store = WorldStore()
    store.write(settings(tabletop), tabletop, support=TABLE)
    hermit = write_inferences(store, tabletop, reasoner="hermit")
    from_hermit = ids(store.query(COMPLETE))
    owlrl = write_inferences(store, tabletop, reasoner="owlrl")
    assert hermit.result.reasoner == "HermiT" and from_hermit == ids(store.query(COMPLETE)) == {"anchor-000000"}
    assert hermit.result.inferred_relations == owlrl.result.inferred_relations


def test_an_inconsistent_world_gets_no_entailments(tabletop) -> None:
    store = WorldStore()
    store.write(settings(tabletop), tabletop, support=TABLE)
    write_inferences(store, tabletop, reasoner="owlrl")
    graph, plate = WriteContext().graph.value, f"{WriteContext().prefix}robot/anchor-000000"
    store._update(f"INSERT DATA {{ GRAPH <{graph}> {{ <{plate}> a <http://www.w3.org/2002/07/owl#Nothing> }} }}")
    report = write_inferences(store, tabletop, reasoner="owlrl")
    assert not report.result.consistent and report.types == report.relations == 0
    assert store.query(COMPLETE) == [] and "INCONSISTENT" in report.summary()


def test_kbrec_reason_writes_into_an_on_disk_store(tmp_path, tabletop, capsys) -> None:
    store = WorldStore(tmp_path / "kb")
    store.write(settings(tabletop), tabletop, WriteContext(robot="waiter"), support=TABLE)
    store.close()
    assert main(["reason", "tabletop", "--store", str(tmp_path / "kb"), "--robot", "waiter"]) == 0
    assert "inferred types" in capsys.readouterr().out
    assert main(["query", "--store", str(tmp_path / "kb"), COMPLETE, "--format", "csv"]) == 0
    assert "anchor-000000" in capsys.readouterr().out
    assert main(["reason", "tabletop", "--store", str(tmp_path / "kb"), "--robot", "nobody"]) == 2
    err = capsys.readouterr().err
    assert "no world of robot 'nobody'" in err and "waiter" in err  # names the robots that are there


def test_a_write_during_reasoning_wins_and_nothing_stale_is_written(tabletop, monkeypatch) -> None:
    """The robot writes its world again while the reasoner runs: the entailments of the old world are not written."""
    import kbrec.writeback._inference as inference

    store = WorldStore()
    anchors = settings(tabletop)
    store.write(anchors, tabletop, support=TABLE)
    reason = inference.check_consistency

    def reason_while_the_robot_writes(*args, **kwargs):
        result = reason(*args, **kwargs)
        store.write(anchors[:4], tabletop, support=TABLE)  # the front setting's knife is gone meanwhile
        return result

    monkeypatch.setattr(inference, "check_consistency", reason_while_the_robot_writes)
    report = write_inferences(store, tabletop, reasoner="owlrl")
    assert report.overtaken and "reason again" in report.summary()
    assert store.query(COMPLETE) == []


def test_a_changed_ontology_drops_the_entailments_and_the_same_one_keeps_them(tmp_path, tabletop) -> None:
    import shutil

    from kbrec._resources import shipped_ontology

    store = WorldStore()
    store.write(settings(tabletop), tabletop, support=TABLE)
    store.add_ontology(tabletop)
    write_inferences(store, tabletop, reasoner="owlrl")
    store.add_ontology(tabletop)  # the same files: nothing changes
    assert ids(store.query(COMPLETE)) == {"anchor-000000"}
    folder = tmp_path / "onto"
    shutil.copytree(shipped_ontology("tabletop").parent, folder)
    edited = folder / "tabletop.owl"
    edited.write_text(edited.read_text(encoding="utf-8").replace("</rdf:RDF>", "<!-- edited -->\n</rdf:RDF>"),
                      encoding="utf-8")
    store.add_ontology(load_domain(edited))  # another version of the ontology: its entailments may differ
    assert store.query(COMPLETE) == []
