"""Issue 19, medium and low findings: each wrong or silent answer a hostile tester found now gets a clear message
(or a right answer), through the CLI exactly as a user runs it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from kbrec import load_domain
from kbrec._resources import ontologies_dir
from kbrec.anchoring import Anchor
from kbrec.cli import main
from kbrec.scenes import SceneFileError, read_scenes
from kbrec.writeback import WorldStore, check_anchors


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("model") / "tabletop.npz"
    assert main(["train", "tabletop", "-n", "80", "--seed", "0", "-o", str(path)]) == 0
    return path


def _scene_file(path: Path, domain, objects: list[dict], header: dict | None = None) -> Path:
    head = header or {"format": "kbrec-scenes", "version": 1, "domain": domain.ontology_iri,
                      "classes": list(domain.class_names)}
    path.write_text(json.dumps(head) + "\n" + json.dumps({"id": "s0", "objects": objects}) + "\n")
    return path


BOX = {"type": "box", "centroid": [0.0, 0.0, 0.76], "extents": [0.1, 0.1, 0.05]}


@pytest.mark.slow
def test_9_a_synthetic_multi_scene_file_is_written_back_with_scene_scoped_ids(model, tmp_path, capsys) -> None:
    scenes = tmp_path / "s.jsonl"
    assert main(["synth", "tabletop", "-n", "20", "--seed", "4", "-o", str(scenes), "-q"]) == 0
    assert main(["recognize", str(model), "--scenes", str(scenes), "--store", str(tmp_path / "kb")]) == 0
    n = read_scenes(scenes).n_nodes
    assert f"wrote {n} objects" in capsys.readouterr().err
    rows = WorldStore(tmp_path / "kb", read_only=True).query(
        "PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#> SELECT ?a WHERE { ?a a kbrec:Anchor }")
    assert len(rows) == n and any(r["a"].endswith("synthetic-3.o0") for r in rows)


def test_9_a_held_store_is_found_before_recognition_starts(model, tmp_path, capsys) -> None:
    scenes = tmp_path / "s.jsonl"
    assert main(["synth", "tabletop", "-n", "2", "--seed", "4", "-o", str(scenes), "-q"]) == 0
    holder = WorldStore(tmp_path / "kb")
    capsys.readouterr()
    assert main(["recognize", str(model), "--scenes", str(scenes), "--store", str(tmp_path / "kb")]) == 2
    captured = capsys.readouterr()
    assert "another process has this store open" in captured.err and captured.out == ""  # nothing recognised first
    holder.close()


def test_10_scenes_of_another_domain_are_refused(model, tmp_path, capsys) -> None:
    office = load_domain("office")
    scenes = _scene_file(tmp_path / "office.jsonl", office, [{"id": "o0", "geometry": BOX}])
    assert main(["recognize", str(model), "--scenes", str(scenes)]) == 2
    err = capsys.readouterr().err
    assert "the scenes are of https://w3id.org/kbrec/ontologies/office" in err
    assert "ontology is of https://w3id.org/kbrec/ontologies/tabletop" in err


@pytest.mark.parametrize("geometry,expect", [
    ({**BOX, "centroid": [1e308, 0.0, 0.76]}, "beyond 1e+06 m; give lengths in metres"),
    ({**BOX, "extents": [1e5, 0.1, 0.1]}, "larger than the domain's largest plausible object (100 m"),
], ids=["far-coordinate", "huge-extent"])
def test_11_implausible_magnitudes_are_refused_by_the_reader(tabletop, tmp_path, capsys, geometry, expect) -> None:
    scenes = _scene_file(tmp_path / "big.jsonl", tabletop, [{"id": "o0", "geometry": geometry}])
    with pytest.raises(SceneFileError, match=expect.replace("(", r"\(").replace("+", r"\+")):
        read_scenes(scenes, domain=tabletop)
    assert main(["scenes", str(scenes), "--domain", "tabletop"]) == 2
    assert expect in capsys.readouterr().err


def test_11_write_back_refuses_implausible_magnitudes(tabletop) -> None:
    names = tabletop.class_names
    far = Anchor(id="a0", class_name=names[0], probability=1.0, distribution={n: float(n == names[0]) for n in names},
                 centroid=(1e308, 0.0, 0.7), extents=(0.1, 0.1, 0.1), last_seen=1.0)
    assert check_anchors([far]) == ["anchor a0: centroid is more than 1e+06 m from the origin (not metres?)"]


def test_14_eval_on_unlabelled_scenes_has_nothing_to_score(model, tabletop, tmp_path, capsys) -> None:
    scenes = _scene_file(tmp_path / "unlabelled.jsonl", tabletop, [{"id": "o0", "geometry": BOX}])
    assert main(["eval", str(model), "--scenes", str(scenes)]) == 1
    err = capsys.readouterr().err
    assert "nothing to score: none of its objects has a label" in err and "nan" not in err


def test_14_a_header_only_file_holds_no_scenes(model, tabletop, tmp_path, capsys) -> None:
    path = tmp_path / "header.jsonl"
    path.write_text(json.dumps({"format": "kbrec-scenes", "version": 1, "domain": tabletop.ontology_iri}) + "\n")
    assert main(["recognize", str(model), "--scenes", str(path)]) == 2
    err = capsys.readouterr().err
    assert "the file holds no scenes (only a header)" in err and "concatenate" not in err


@pytest.mark.parametrize("confidence,expect", [([0.0] * 9, "sum to 0"), ([-1.0] + [0.5] * 8, "is not valid under any of the given schemas")])
def test_14_confidences_that_say_nothing_are_refused(tabletop, tmp_path, confidence, expect) -> None:
    scenes = _scene_file(tmp_path / "c.jsonl", tabletop, [{"id": "o0", "geometry": BOX, "confidence": confidence}])
    with pytest.raises(SceneFileError, match=expect):
        read_scenes(scenes, domain=tabletop)


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory, tabletop):
    names = tabletop.class_names
    anchors = [Anchor.from_distribution(id=f"a{i}", distribution={n: (0.9 if n == names[i] else 0.1 / 8) for n in names},
                                        centroid=(0.2 * i, 0.0, 0.76), extents=(0.1, 0.1, 0.02), last_seen=1.0)
               for i in range(3)]
    path = tmp_path_factory.mktemp("kb") / "world"
    store = WorldStore(path)
    store.write(anchors, tabletop)
    store.close()
    return path


def test_15_an_update_is_refused_with_where_updates_go(store_dir, capsys) -> None:
    before = sorted(p.name for p in store_dir.iterdir())
    assert main(["query", "--store", str(store_dir), "PREFIX x: <urn:x#>\n# drop it all\nDROP ALL"]) == 2
    err = capsys.readouterr().err
    assert "this is a SPARQL update (DROP ...), and kbrec query only reads" in err
    assert WorldStore(store_dir, read_only=True).query("ASK { ?s ?p ?o }") == [{"ask": True}]
    assert sorted(p.name for p in store_dir.iterdir()) == before


@pytest.mark.parametrize("binds,expect", [(["nope=1"], "the query has no variable ?nope (it has ?a, ?p)"),
                                          (["a=1", "a=2"], "--bind a: given twice")])
def test_15_bind_names_must_exist_and_appear_once(store_dir, capsys, binds, expect) -> None:
    query = "SELECT ?a ?p WHERE { ?a ?p 1 }"
    assert main(["query", "--store", str(store_dir), query, *[x for b in binds for x in ("--bind", b)]]) == 2
    assert expect in capsys.readouterr().err


def test_16_a_broken_sibling_file_prints_no_traceback_for_an_unresolved_import(tmp_path, capsys) -> None:
    (tmp_path / "a.owl").write_text(
        '<?xml version="1.0"?>\n<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" '
        'xmlns:owl="http://www.w3.org/2002/07/owl#">\n  <owl:Ontology rdf:about="https://example.org/a">\n'
        '    <owl:imports rdf:resource="https://example.org/missing"/>\n  </owl:Ontology>\n</rdf:RDF>\n')
    (tmp_path / "b.owl").write_text(
        '<?xml version="1.0"?>\n<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" '
        'xmlns:owl="http://www.w3.org/2002/07/owl#" xmlns:ex="https://example.org/">\n'
        '  <owl:Ontology rdf:about="https://example.org/b"/>\n  <rdf:Description rdf:about="https://example.org/x">'
        '<ex:v rdf:datatype="http://www.w3.org/2001/XMLSchema#decimal">abc</ex:v></rdf:Description>\n</rdf:RDF>\n')
    assert main(["domain", str(tmp_path / "a.owl")]) == 2
    err = capsys.readouterr().err
    assert "imports <https://example.org/missing>, which resolves to no local file" in err
    assert "Traceback" not in err and "InvalidOperation" not in err


@pytest.mark.slow
def test_16_non_convergence_is_one_line_without_source(model, tabletop, tmp_path, capsys) -> None:
    rng = np.random.default_rng(0)
    objects = [{"id": f"o{i}", "geometry": {**BOX, "centroid": [float(x), float(y), 0.76], "extents": [0.05, 0.05, 0.03]}}
               for i, (x, y) in enumerate(rng.uniform(-0.3, 0.3, (1500, 2)))]
    scenes = tmp_path / "dense.jsonl"
    head = {"format": "kbrec-scenes", "version": 1, "domain": tabletop.ontology_iri, "classes": list(tabletop.class_names)}
    support = {"centroid": [0, 0, 0.75], "polygon": [[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]}
    scenes.write_text(json.dumps(head) + "\n" + json.dumps({"id": "s0", "support": support, "objects": objects}) + "\n")
    dense_model = tmp_path / "joint.npz"  # the published joint training: strong pairwise weights, BP struggles
    assert main(["train", "tabletop", "-n", "80", "--training", "joint", "-o", str(dense_model)]) == 0
    capsys.readouterr()
    assert main(["recognize", str(dense_model), "--scenes", str(scenes)]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "did not converge" in line]
    assert len(lines) == 1 and lines[0].startswith("kbrec recognize: note: belief propagation did not converge on 1 "
                                                   "of the 1 scenes")
    assert "warnings.warn" not in err and ".py:" not in err and "Warning:" not in err


def test_16_a_file_that_is_not_a_ply_says_so(tmp_path, capsys) -> None:
    path = tmp_path / "frame.ply"
    path.write_bytes(b"PK\x03\x04 not a point cloud at all\n" * 10)
    assert main(["segment", str(path), "-o", str(tmp_path / "s.jsonl")]) == 2
    captured = capsys.readouterr()
    assert "not a PLY file (it does not begin with the line 'ply')" in captured.err
    assert "RPly" not in captured.err + captured.out


def test_16_an_external_entity_is_refused_for_what_it_is(tmp_path) -> None:
    from kbrec import OntologyLoadError

    for name in ("core.owl", "catalog-v001.xml", "office.owl"):
        shutil.copy(ontologies_dir() / name, tmp_path)
    text = (tmp_path / "office.owl").read_text()
    doctype = '<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n  <!ENTITY xxe SYSTEM "file:///etc/passwd">\n]>'
    (tmp_path / "office.owl").write_text(text.replace('<?xml version="1.0"?>', doctype, 1))
    with pytest.raises(OntologyLoadError, match=r"refused: it declares external entities \(&xxe; -> file:///etc/passwd\)"):
        load_domain(tmp_path / "office.owl")


def test_16_a_cloud_in_centimetres_is_offered_both_scales(tmp_path, capsys) -> None:
    from kbrec.perception import Cloud, write_cloud

    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(-250, 250, 4000), rng.uniform(0, 400, 4000), rng.uniform(0, 250, 4000)]  # a 5 m room
    write_cloud(tmp_path / "cm.ply", Cloud(points))
    assert main(["segment", str(tmp_path / "cm.ply"), "-o", str(tmp_path / "s.jsonl")]) == 2
    err = capsys.readouterr().err
    assert "In centimetres it would span 4.9" in err and "--scale 0.01" in err and "--scale 0.001" in err
