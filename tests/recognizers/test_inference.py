"""ICM, loopy BP and exact variable elimination against brute force and against pgmpy."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from kbrec._errors import InferenceError
from kbrec.recognizers import exact_map, exact_marginals, graph_coloring, icm, loopy_bp, scores


def small_model(rng, n=6, m=8, k=3, scale=1.0):
    pairs = list(itertools.combinations(range(n), 2))
    chosen = sorted(rng.choice(len(pairs), size=m, replace=False))
    edges = np.array([pairs[c] for c in chosen], dtype=np.int64)
    return rng.normal(size=(n, k)) * scale, rng.normal(size=(len(edges), k, k)) * scale, edges


def brute_force(unary, pairwise, edges):
    n, k = unary.shape
    states = np.array(list(itertools.product(range(k), repeat=n)))
    logp = np.array([scores(unary, pairwise, edges, y)[0] for y in states])
    p = np.exp(logp - logp.max())
    p /= p.sum()
    marginals = np.stack([np.bincount(states[:, i], weights=p, minlength=k) for i in range(n)])
    return states[np.argmax(logp)], marginals


def test_exact_matches_brute_force(rng) -> None:
    for _ in range(15):
        u, p, e = small_model(rng)
        best, marg = brute_force(u, p, e)
        assert np.array_equal(exact_map(u, p, e), best)
        assert np.allclose(exact_marginals(u, p, e), marg, atol=1e-10)


def test_bp_is_exact_on_trees(rng) -> None:
    for _ in range(10):
        n, k = 7, 3
        edges = np.array([[rng.integers(0, i), i] for i in range(1, n)], dtype=np.int64)  # a random tree
        edges.sort(axis=1)
        u, p = rng.normal(size=(n, k)), rng.normal(size=(len(edges), k, k))
        best, marg = brute_force(u, p, edges)
        assert np.allclose(loopy_bp(u, p, edges, mode="sum", tol=1e-10, max_iter=500).beliefs, marg, atol=1e-6)
        assert np.array_equal(loopy_bp(u, p, edges, mode="max", tol=1e-10, max_iter=500).labels, best)


def test_icm_and_loopy_bp_against_exact_on_loopy_graphs(rng) -> None:
    icm_hits = bp_hits = 0
    worst = 0.0
    trials = 40
    for _ in range(trials):
        u, p, e = small_model(rng, scale=0.7)
        best, marg = brute_force(u, p, e)
        labels, _ = icm(u, p, e, restarts=4, random_state=0)
        icm_hits += np.array_equal(labels, best)
        assert scores(u, p, e, labels)[0] <= scores(u, p, e, best)[0] + 1e-9
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            bp = loopy_bp(u, p, e, mode="max", max_iter=300)
            bp_hits += np.array_equal(bp.labels, best)
            worst = max(worst, float(np.abs(loopy_bp(u, p, e, mode="sum", max_iter=300).beliefs - marg).max()))
    # Loopy graphs with random potentials: both are approximations, so the test asks for "mostly right".
    assert icm_hits >= 0.8 * trials and bp_hits >= 0.8 * trials
    assert worst < 0.15


def test_batched_inference_equals_scene_by_scene(rng) -> None:
    models = [small_model(rng) for _ in range(5)]
    unary = np.concatenate([m[0] for m in models])
    pairwise = np.concatenate([m[1] for m in models])
    edges = np.concatenate([m[2] + 6 * s for s, m in enumerate(models)])
    node_ptr = np.arange(0, 31, 6)
    assert np.array_equal(exact_map(unary, pairwise, edges, node_ptr=node_ptr),
                          np.concatenate([exact_map(*m) for m in models]))
    bp = loopy_bp(unary, pairwise, edges, mode="sum", max_iter=300, warn=False).beliefs
    for s, m in enumerate(models):
        assert np.allclose(bp[6 * s:6 * s + 6], loopy_bp(*m, mode="sum", max_iter=300, warn=False).beliefs, atol=1e-6)


def test_coloring_is_proper(rng) -> None:
    edges = np.array(sorted({tuple(sorted(rng.choice(200, 2, replace=False))) for _ in range(800)}), dtype=np.int64)
    color = graph_coloring(200, edges, rng)
    assert np.all(color[edges[:, 0]] != color[edges[:, 1]]) and color.min() == 0


def test_bp_reports_non_convergence(rng) -> None:
    u, p, e = small_model(rng, n=8, m=20, scale=4.0)
    with pytest.warns(UserWarning, match="did not converge"):
        result = loopy_bp(u, p, e, mode="max", damping=0.0, max_iter=3, tol=1e-12)
    assert not result.converged and result.n_iter == 3
    with pytest.raises(ValueError, match="mode not supported: 'trw'"):
        loopy_bp(u, p, e, mode="trw")


def test_exact_refuses_graphs_too_dense(rng) -> None:
    n, k = 14, 7
    edges = np.array(list(itertools.combinations(range(n), 2)), dtype=np.int64)
    with pytest.raises(InferenceError, match="too densely connected"):
        exact_map(rng.normal(size=(n, k)), rng.normal(size=(len(edges), k, k)), edges)


def test_agrees_with_pgmpy(rng) -> None:
    pytest.importorskip("pgmpy")
    from pgmpy.factors.discrete import DiscreteFactor
    from pgmpy.inference import VariableElimination
    from pgmpy.models import DiscreteMarkovNetwork

    for _ in range(3):
        n, k = 7, 3
        u, p, e = small_model(rng, n=n, m=10, k=k)
        net = DiscreteMarkovNetwork()
        net.add_nodes_from([f"x{i}" for i in range(n)])
        net.add_edges_from([(f"x{a}", f"x{b}") for a, b in e])
        factors = [DiscreteFactor([f"x{i}"], [k], np.exp(u[i])) for i in range(n)]
        factors += [DiscreteFactor([f"x{a}", f"x{b}"], [k, k], np.exp(p[t])) for t, (a, b) in enumerate(e)]
        net.add_factors(*factors)
        ve = VariableElimination(net)
        their_map = ve.map_query(variables=[f"x{i}" for i in range(n)], show_progress=False)
        assert [int(their_map[f"x{i}"]) for i in range(n)] == exact_map(u, p, e).tolist()
        ours = exact_marginals(u, p, e)
        for i in range(n):
            theirs = ve.query(variables=[f"x{i}"], show_progress=False).values
            assert np.allclose(theirs / theirs.sum(), ours[i], atol=1e-8)
