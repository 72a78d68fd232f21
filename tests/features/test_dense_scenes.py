"""Dense scenes (issue 19, finding 5): 10,000 boxes on one table. The context edges are each object's nearest
within the context range, at most the domain's ``contextNeighbours`` per end, so that edges, memory and time grow
linearly with the objects; scenes sparser than the cap keep every edge within range."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.cli import main
from kbrec.features import context_edges
from kbrec.geometry import box_gap
from kbrec.scenes import read_scenes
from kbrec.synth import generate_scenes


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


def _dense_file(path, domain, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-0.7, -0.45], [0.7, 0.45], size=(n, 2))
    objects = [{"id": f"o{i}", "geometry": {"type": "box", "centroid": [float(x), float(y), 0.76],
                                            "extents": [0.05, 0.05, 0.03], "yaw": float(rng.uniform(0, 3))}}
               for i, (x, y) in enumerate(xy)]
    header = {"format": "kbrec-scenes", "version": 1, "domain": domain.ontology_iri, "classes": list(domain.class_names)}
    scene = {"id": "dense", "support": {"centroid": [0, 0, 0.75],
                                        "polygon": [[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]},
             "objects": objects}
    path.write_text(json.dumps(header) + "\n" + json.dumps(scene) + "\n")
    return path


def test_the_domain_states_its_cap(tabletop) -> None:
    assert tabletop.context_neighbours == 24  # kbrec:contextNeighbours in tabletop.owl


def test_a_dense_scene_gets_at_most_k_neighbours_per_object_and_the_nearest_first(tmp_path, tabletop) -> None:
    batch = read_scenes(_dense_file(tmp_path / "dense.jsonl", tabletop, 10_000), domain=tabletop)
    k = tabletop.context_neighbours
    edges = context_edges(batch.node_ptr, batch.primitives, tabletop.context_range, max_neighbours=k)
    n = batch.n_nodes
    assert len(edges) <= n * k  # uncapped, every pair within 0.25 m: about 5 million
    assert np.all(edges[:, 0] < edges[:, 1]) and len(np.unique(edges, axis=0)) == len(edges)
    assert np.all(box_gap(batch.primitives, edges[:, 0], edges[:, 1]) <= tabletop.context_range)
    degree = np.bincount(edges.ravel(), minlength=n)
    assert degree.min() >= k  # every object keeps (at least) its own k nearest
    # each object's single nearest neighbour (by centroid, here boxes of one size) is among its edges
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(batch.primitives.centroid).query(batch.primitives.centroid, k=2)
    pairs = {(min(a, b), max(a, b)) for a, b in zip(range(n), nearest[:, 1])}
    kept = set(map(tuple, edges.tolist()))
    assert len(pairs & kept) / len(pairs) > 0.99


@pytest.mark.parametrize("name", ["office", "home", "tabletop"])
def test_scenes_sparser_than_the_cap_keep_every_edge_within_range(name) -> None:
    domain = load_domain(name)
    batch = generate_scenes(domain, n_scenes=60, random_state=3)
    every = context_edges(batch.node_ptr, batch.primitives, domain.context_range)
    capped = context_edges(batch.node_ptr, batch.primitives, domain.context_range,
                           max_neighbours=domain.context_neighbours)
    assert np.bincount(every.ravel()).max() <= domain.context_neighbours
    assert np.array_equal(every, capped)


def test_a_cap_of_one_keeps_only_mutual_or_own_nearest() -> None:
    from kbrec.geometry import Primitives

    centroid = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.3, 0, 0], [0.35, 0, 0]])
    p = Primitives.boxes(centroid, np.full((4, 3), 0.02))
    edges = context_edges(np.array([0, 4]), p, 1.0, max_neighbours=1)
    assert edges.tolist() == [[0, 1], [2, 3]]
    with pytest.raises(ValueError, match="max_neighbours must be >= 1"):
        context_edges(np.array([0, 4]), p, 1.0, max_neighbours=0)


@pytest.mark.slow
def test_kbrec_recognize_takes_a_10000_object_scene(tmp_path, tabletop, capsys) -> None:
    """The issue's case through the CLI: it ran 170 s to 17 GB before; now seconds (bench_dense.py has figures)."""
    scenes = _dense_file(tmp_path / "dense.jsonl", tabletop, 10_000)
    model = tmp_path / "m.npz"
    assert main(["train", "tabletop", "-n", "100", "-o", str(model)]) == 0
    assert main(["recognize", str(model), "--scenes", str(scenes), "-o", str(tmp_path / "out.jsonl")]) == 0
    assert read_scenes(tmp_path / "out.jsonl").n_nodes == 10_000
