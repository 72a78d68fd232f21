"""Inference on batches of scene graphs in log space: ICM, loopy belief propagation, exact variable elimination.

All functions take log-potentials (scores; the energy is their negative): ``unary`` of shape (n_nodes, n_classes)
and ``pairwise`` of shape (n_edges, n_classes, n_classes) for edges (i, j), ``pairwise[e, a, b]`` being the score
of node i in class a and node j in class b. A batch is one block-diagonal graph, so many scenes run at once.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.special import logsumexp

from kbrec._errors import ConvergenceWarning, InferenceError
from kbrec._random import RandomState, check_random_state

__all__ = ["BPResult", "icm", "loopy_bp", "exact_map", "exact_marginals", "scores", "graph_coloring"]

Array = NDArray[np.float64]
Ints = NDArray[np.int64]
_SMALL_SCENE = 64  # scenes up to this size are swept node by node, all scenes at once
_OSCILLATION_CHECK, _SAFE_DAMPING = 20, 0.5  # BP: light damping converges fastest; heavier damping stops oscillation


def _rowmax(x: Array) -> Array:
    """Maximum of each row. NumPy's ``max(axis=1)`` is ten times slower on the narrow (n, k) arrays used here."""
    if len(x) < 2048:  # below this, one reduction call costs less than a Python loop over the columns
        return x.max(axis=1)
    out = x[:, 0].copy()
    for c in range(1, x.shape[1]):
        np.maximum(out, x[:, c], out=out)
    return out


def _softmax_rows(x: Array) -> Array:
    """Normalised exponentials of each row (log-beliefs to probabilities), without SciPy's slow narrow-axis
    reductions: the row sums are a matrix product."""
    e = np.exp(x - _rowmax(x)[:, None])
    e /= (e @ np.ones(x.shape[1], dtype=x.dtype))[:, None]
    return e


def _rowargmax(x: Array) -> Ints:
    """Index of each row's maximum (the first one on ties), by the same column sweep."""
    if len(x) < 2048:
        return np.argmax(x, axis=1)
    best = x[:, 0].copy()
    arg = np.zeros(len(x), dtype=np.int64)
    for c in range(1, x.shape[1]):
        better = x[:, c] > best
        best[better] = x[better, c]
        arg[better] = c
    return arg


def scores(unary: Array, pairwise: Array, edges: Ints, labels: Ints, scene_of: Ints | None = None, n_scenes: int = 1) -> Array:
    """Total log-potential of a labelling (minus its energy), per scene when ``scene_of`` is given."""
    node = unary[np.arange(len(labels)), labels]
    edge = pairwise[np.arange(len(edges)), labels[edges[:, 0]], labels[edges[:, 1]]] if len(edges) else np.zeros(0)
    if scene_of is None:
        return np.array([node.sum() + edge.sum()])
    total = np.bincount(scene_of, weights=node, minlength=n_scenes)
    if len(edges):
        total += np.bincount(scene_of[edges[:, 0]], weights=edge, minlength=n_scenes)
    return total


def graph_coloring(n_nodes: int, edges: Ints, rng: np.random.Generator) -> Ints:
    """A proper colouring (no edge joins two nodes of one colour), built colour by colour from maximal independent
    sets found with random priorities (Luby). Vectorised over the edge list."""
    color = np.full(n_nodes, -1, dtype=np.int64)
    if len(edges) == 0:
        color[:] = 0
        return color
    ei, ej = edges[:, 0], edges[:, 1]
    prio = rng.random(n_nodes)
    remaining = np.ones(n_nodes, bool)
    c = 0
    while remaining.any():
        cand = remaining.copy()
        chosen = np.zeros(n_nodes, bool)
        while cand.any():
            both = cand[ei] & cand[ej]
            loser = np.zeros(n_nodes, bool)
            loser[ei[both & (prio[ei] < prio[ej])]] = True
            loser[ej[both & (prio[ej] < prio[ei])]] = True
            win = cand & ~loser
            chosen |= win
            cand &= ~win
            blocked = np.zeros(n_nodes, bool)
            blocked[ej[win[ei]]] = True
            blocked[ei[win[ej]]] = True
            cand &= ~blocked
        color[chosen] = c
        remaining &= ~chosen
        c += 1
    return color


def _incidence(n_nodes: int, edges: Ints, dtype: type = np.float64) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Node-by-edge incidence matrices of the edges' first and second ends (dense for tiny graphs, where a sparse
    product's set-up costs more than the product)."""
    if n_nodes * len(edges) <= 20_000:
        src = np.zeros((n_nodes, len(edges)), dtype)
        dst = np.zeros((n_nodes, len(edges)), dtype)
        src[edges[:, 0], np.arange(len(edges))] = 1.0
        dst[edges[:, 1], np.arange(len(edges))] = 1.0
        return src, dst  # type: ignore[return-value]
    e = np.arange(len(edges))
    ones = np.ones(len(edges), dtype=dtype)
    src = sp.csr_matrix((ones, (edges[:, 0], e)), shape=(n_nodes, len(edges)))
    dst = sp.csr_matrix((ones, (edges[:, 1], e)), shape=(n_nodes, len(edges)))
    return src, dst


def _accumulator(rows: Ints, n_rows: int, dtype: type):
    """A function adding the rows of a (len(rows), k) array into ``out[rows]``: ``np.add.at`` for few rows (no set-up
    cost, which dominates small graphs), a prebuilt sparse matrix for many (faster per row)."""
    if len(rows) < 256:
        return lambda out, values: np.add.at(out, rows, values)
    matrix = sp.csr_matrix((np.ones(len(rows), dtype), (rows, np.arange(len(rows)))), shape=(n_rows, len(rows)))

    def add(out: Array, values: Array) -> None:
        out += matrix @ values

    return add


def _greedy_classes_small(n: int, edges: Ints) -> tuple[list[Ints], list[list[int]]]:
    """Colour classes of one small graph by greedy colouring in plain Python (cheaper than arrays at this size),
    with the graph's neighbour lists."""
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges.tolist():
        neighbours[a].append(b)
        neighbours[b].append(a)
    color = [-1] * n
    classes: list[list[int]] = []
    for v in range(n):
        used = {color[u] for u in neighbours[v]}
        c = 0
        while c in used:
            c += 1
        color[v] = c
        if c == len(classes):
            classes.append([])
        classes[c].append(v)
    return [np.array(c, dtype=np.int64) for c in classes], neighbours


def _greedy_coloring_by_position(node_ptr: Ints, edges: Ints) -> Ints:
    """Greedy colouring of many small scenes at once: the t-th node of every scene takes the smallest colour none of
    its earlier neighbours has. Edges must join a lower to a higher node index of the same scene."""
    sizes = np.diff(node_ptr)
    n = int(node_ptr[-1])
    scene_of = np.repeat(np.arange(len(sizes)), sizes)
    position = np.arange(n) - node_ptr[scene_of]
    color = np.zeros(n, dtype=np.int64)
    if len(edges) == 0:
        return color
    width = int(sizes.max())
    later = position[edges[:, 1]]
    order = np.argsort(later, kind="stable")
    bounds = np.searchsorted(later[order], np.arange(width + 1))
    for t in range(1, width):
        nodes = node_ptr[:-1][sizes > t] + t
        row = np.full(n, -1)
        row[nodes] = np.arange(len(nodes))
        sel = order[bounds[t]:bounds[t + 1]]
        used = np.zeros((len(nodes), width + 1), bool)
        used[row[edges[sel, 1]], color[edges[sel, 0]]] = True
        color[nodes] = np.argmin(used, axis=1)
    return color


def icm(unary: Array, pairwise: Array, edges: Ints, *, node_ptr: Ints | None = None, max_iter: int = 50,
        restarts: int = 0, random_state: RandomState = None, init: Ints | None = None) -> tuple[Ints, int]:
    """Iterated conditional modes (Besag 1986): each node in turn takes its best class given its neighbours.

    Nodes are updated one colour class at a time, which equals a sequential sweep (no two neighbours move at once).
    A scene whose labels did not change in a sweep is done and is left out of later sweeps. The first run starts
    from the unary argmax (or ``init``); each restart starts from random labels, and each scene keeps its
    best-scoring labelling. Returns (labels, sweeps of the first run).
    """
    n, k = unary.shape
    node_ptr = np.array([0, n]) if node_ptr is None else node_ptr
    n_scenes = len(node_ptr) - 1
    ei, ej = (edges[:, 0], edges[:, 1]) if len(edges) else (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if n_scenes == 1 and n <= _SMALL_SCENE:
        run = _dense_icm(unary, pairwise, ei, ej, *_greedy_classes_small(n, edges), max_iter)
        scene_of = np.zeros(n, dtype=np.int64)
    else:
        sizes = np.diff(node_ptr)
        scene_of = np.repeat(np.arange(n_scenes), sizes)
        if n and sizes.max() <= _SMALL_SCENE and (len(edges) == 0 or np.all(edges[:, 0] < edges[:, 1])):
            color = _greedy_coloring_by_position(node_ptr, edges)
        else:
            color = graph_coloring(n, edges, check_random_state(random_state))
        order = np.argsort(color, kind="stable")
        bounds = np.searchsorted(color[order], np.arange(int(color.max()) + 2)) if n else np.zeros(1, np.int64)
        classes = [order[bounds[c]:bounds[c + 1]] for c in range(len(bounds) - 1)]
        run = _sparse_icm(unary, pairwise, ei, ej, classes, scene_of, n_scenes, max_iter)

    start = _rowargmax(unary) if init is None else np.asarray(init, dtype=np.int64).copy()
    best, n_iter = run(start)
    if restarts:
        rng = check_random_state(random_state)  # made only when needed: creating a generator costs ~20 us
        best_score = scores(unary, pairwise, edges, best, scene_of, n_scenes)
        for _ in range(restarts):
            cand, _ = run(rng.integers(0, k, n))
            cand_score = scores(unary, pairwise, edges, cand, scene_of, n_scenes)
            better = cand_score > best_score + 1e-12
            if better.any():
                take = better[scene_of]
                best[take] = cand[take]
                best_score = np.where(better, cand_score, best_score)
    return best, n_iter


def _dense_icm(unary: Array, pairwise: Array, ei: Ints, ej: Ints, classes: list[Ints], neighbours: list[list[int]],
               max_iter: int):
    """ICM sweeps for one small graph on a dense table of edge scores (zero where there is no edge): each colour
    class is one matrix-vector product, and the bookkeeping is plain Python, cheaper at this size."""
    n, k = unary.shape
    # table[i, a, j, b]: the score of node i in class a next to node j in class b (0 without an edge). Per class,
    # its rows form a (class size * k, n * k) matrix, so the scores given everyone's labels are one product with
    # the labels' one-hot vector.
    table = np.zeros((n, k, n, k), dtype=unary.dtype)
    table[ei, :, ej, :] = pairwise
    table[ej, :, ei, :] = np.swapaxes(pairwise, 1, 2)
    rows_of = table.reshape(n, k, n * k)
    parts = [(nodes.tolist(), unary[nodes], rows_of[nodes].reshape(-1, n * k)) for nodes in classes]

    def run(labels: Ints) -> tuple[Ints, int]:
        onehot = np.zeros(n * k, dtype=unary.dtype)
        onehot[np.arange(n) * k + labels] = 1.0
        # Only nodes with a neighbour that moved since their last update ("stale") need another look.
        stale = [True] * n
        for sweep in range(1, max_iter + 1):
            for members, own, rows in parts:
                if not any(stale[v] for v in members):
                    continue
                for v in members:
                    stale[v] = False
                best = np.argmax(own + (rows @ onehot).reshape(-1, k), axis=1).tolist()
                for v, c in zip(members, best):
                    old = int(labels[v])
                    if old != c:
                        onehot[v * k + old] = 0.0
                        onehot[v * k + c] = 1.0
                        labels[v] = c
                        for u in neighbours[v]:
                            stale[u] = True
            if not any(stale):
                return labels, sweep
        return labels, max_iter

    return run


def _sparse_icm(unary: Array, pairwise: Array, ei: Ints, ej: Ints, classes: list[Ints], scene_of: Ints, n_scenes: int,
                max_iter: int):
    """ICM sweeps for a batch of scenes on edge lists; a scene that did not change in a sweep sits out the next."""
    n = len(unary)
    plan = []
    for nodes in classes:
        pos = np.full(n, -1)
        pos[nodes] = np.arange(len(nodes))
        as_src = np.flatnonzero(pos[ei] >= 0)
        as_dst = np.flatnonzero(pos[ej] >= 0)
        rows_src, rows_dst = pos[ei[as_src]], pos[ej[as_dst]]
        plan.append((nodes, scene_of[nodes], as_src, as_dst, rows_src, rows_dst, scene_of[ei[as_src]], scene_of[ej[as_dst]],
                     _accumulator(rows_src, len(nodes), unary.dtype), _accumulator(rows_dst, len(nodes), unary.dtype)))

    def run(labels: Ints) -> tuple[Ints, int]:
        active = np.ones(n_scenes, bool)
        for sweep in range(1, max_iter + 1):
            changed = np.zeros(n_scenes, bool)
            everyone = bool(active.all())
            for nodes, node_scene, as_src, as_dst, rows_src, rows_dst, src_scene, dst_scene, add_src, add_dst in plan:
                s = unary[nodes].copy()
                if everyone:
                    if len(as_src):
                        add_src(s, pairwise[as_src, :, labels[ej[as_src]]])
                    if len(as_dst):
                        add_dst(s, pairwise[as_dst, labels[ei[as_dst]], :])
                    take = slice(None)
                else:
                    take = np.flatnonzero(active[node_scene])
                    if len(take) == 0:
                        continue
                    e = as_src[active[src_scene]]
                    np.add.at(s, rows_src[active[src_scene]], pairwise[e, :, labels[ej[e]]])
                    e = as_dst[active[dst_scene]]
                    np.add.at(s, rows_dst[active[dst_scene]], pairwise[e, labels[ei[e]], :])
                    s = s[take]
                new = _rowargmax(s)
                moved = new != labels[nodes[take]]
                if moved.any():
                    labels[nodes[take]] = new
                    changed[node_scene[take][moved]] = True
            if not changed.any():
                return labels, sweep
            active = changed
        return labels, max_iter

    return run


@dataclass(frozen=True)
class BPResult:
    """Loopy belief propagation's answer.

    ``beliefs`` are marginals (sum-product) or normalised max-marginals (max-product), shape (n_nodes, n_classes);
    ``labels`` their argmax; ``converged`` tells whether the largest message change fell below ``tol``; ``delta`` is
    that change at the last iteration; ``unconverged_scenes`` counts the scenes (of those with edges) whose messages
    still changed by more than ``tol`` when the iterations ran out.
    """

    beliefs: Array
    labels: Ints
    converged: bool
    n_iter: int
    delta: float
    unconverged_scenes: int = 0


def loopy_bp(unary: Array, pairwise: Array, edges: Ints, *, mode: str = "sum", damping: float = 0.5, tol: float = 1e-6,
             max_iter: int = 100, node_ptr: Ints | None = None, warn: bool = True) -> BPResult:
    """Loopy belief propagation with a flooding schedule, damped, in log space.

    ``mode="sum"`` gives marginals (sum-product), ``mode="max"`` max-marginals for MAP (max-product). Exact on trees.
    Messages are normalised log-vectors. Sum-product multiplies by ``exp(pairwise - max)`` once computed, so each
    iteration needs no exponential of the (n_edges, k, k) table. With ``node_ptr``, each scene stops when its own
    messages have converged: once the scenes still running hold less than half of the edges, they continue as a
    smaller, compacted problem, so a few slow scenes cost little.
    """
    if mode not in ("sum", "max"):
        raise ValueError(f"mode not supported: {mode!r}; use 'sum' or 'max'")
    if not 0.0 <= damping < 1.0:
        raise ValueError(f"damping must be in [0, 1), got {damping}")
    n, k = unary.shape
    if not (np.isfinite(unary).all() and np.isfinite(pairwise).all()):
        raise InferenceError("loopy BP needs finite log-potentials, but some are NaN or infinite (features too large for "
                             "the potentials' precision?); check the features, or clip them")
    if len(edges) == 0:
        beliefs = np.exp(unary - logsumexp(unary, axis=1, keepdims=True))
        return BPResult(beliefs, _rowargmax(unary), True, 0, 0.0, 0)
    dtype = np.result_type(unary, pairwise)
    unary, pairwise = unary.astype(dtype, copy=False), pairwise.astype(dtype, copy=False)
    if node_ptr is None:
        edge_scene = np.zeros(len(edges), dtype=np.int64)
    else:
        edge_scene = np.searchsorted(node_ptr, edges[:, 0], side="right") - 1
        if np.any(np.diff(edge_scene) < 0):  # group edges by scene (messages are internal; beliefs do not depend on it)
            order = np.argsort(edge_scene, kind="stable")
            edges, pairwise, edge_scene = edges[order], pairwise[order], edge_scene[order]
    to_j = np.zeros((len(edges), k), dtype)  # message i -> j, over j's classes
    to_i = np.zeros((len(edges), k), dtype)  # message j -> i, over i's classes
    iterations, delta, unconverged = _propagate(unary, pairwise, edges, edge_scene, to_j, to_i, mode, damping, tol,
                                                max_iter)
    src, dst = _incidence(n, edges, dtype)
    belief = unary + src @ to_i + dst @ to_j
    beliefs = _softmax_rows(belief)
    converged = delta < tol
    if not converged and warn:
        warnings.warn(ConvergenceWarning(f"loopy BP ({mode}-product) did not converge in {max_iter} iterations "
                                         f"(largest last change {delta:.2e} > tol {tol:.0e}); raise max_iter or damping"), stacklevel=2)
    return BPResult(beliefs, _rowargmax(belief), converged, iterations, delta, unconverged)


def _propagate(unary: Array, pairwise: Array, edges: Ints, edge_scene: Ints, to_j: Array, to_i: Array, mode: str,
               damping: float, tol: float, budget: int) -> tuple[int, float, int]:
    """Update the messages in place, all edges at once, until every scene has converged or ``budget`` iterations
    are spent; hand the scenes still running to a compacted sub-problem once they hold under half the edges.
    Returns (iterations used, largest last change, scenes not converged). Edges must be grouped by scene."""
    n, k = unary.shape
    dtype = unary.dtype
    tiny = np.finfo(dtype).tiny
    ei, ej = edges[:, 0], edges[:, 1]
    src, dst = _incidence(n, edges, dtype)
    if mode == "sum":
        shift = pairwise.max(axis=(1, 2), keepdims=True)
        table = np.exp(np.maximum(pairwise - shift, np.log(tiny)))   # (E, k, k), in (0, 1]
        table_t = np.ascontiguousarray(np.swapaxes(table, 1, 2))

        def to_j_of(cav: Array) -> Array:
            v = np.exp(cav - _rowmax(cav)[:, None])
            return np.log(np.matmul(v[:, None, :], table)[:, 0, :] + tiny)

        def to_i_of(cav: Array) -> Array:
            v = np.exp(cav - _rowmax(cav)[:, None])
            return np.log(np.matmul(v[:, None, :], table_t)[:, 0, :] + tiny)
    else:
        def to_j_of(cav: Array) -> Array:
            return (cav[:, :, None] + pairwise).max(axis=1)

        def to_i_of(cav: Array) -> Array:
            return (cav[:, None, :] + pairwise).max(axis=2)

    starts = np.flatnonzero(np.r_[True, edge_scene[1:] != edge_scene[:-1]])
    lengths = np.diff(np.r_[starts, len(edges)])
    belief = unary + src @ to_i + dst @ to_j  # unary plus all incoming messages, kept up to date
    delta = np.inf
    for it in range(1, budget + 1):
        new_j = to_j_of(belief[ei] - to_i)
        new_i = to_i_of(belief[ej] - to_j)
        new_j -= _rowmax(new_j)[:, None]
        new_i -= _rowmax(new_i)[:, None]
        new_j -= to_j  # from here on: the change of each message
        new_i -= to_i
        change = np.maximum(_rowmax(np.abs(new_j)), _rowmax(np.abs(new_i)))
        step_j = new_j
        step_j *= 1.0 - damping
        step_i = new_i
        step_i *= 1.0 - damping
        to_j += step_j
        to_i += step_i
        belief += src @ step_i + dst @ step_j
        scene_change = np.maximum.reduceat(change, starts)
        delta = float(scene_change.max())
        if delta < tol or it == budget:
            return it, delta, int(np.count_nonzero(~(scene_change < tol)))
        if it == _OSCILLATION_CHECK and damping < _SAFE_DAMPING:
            damping = _SAFE_DAMPING  # still running after this many iterations: most likely oscillating, so damp more
        running = np.repeat(~(scene_change < tol), lengths)  # a NaN change is not convergence
        if 2 * np.count_nonzero(running) < len(edges):
            rows = np.flatnonzero(running)
            nodes, inverse = np.unique(edges[rows], return_inverse=True)
            sub_j, sub_i = to_j[rows], to_i[rows]
            used, delta, unconverged = _propagate(unary[nodes], pairwise[rows], inverse.reshape(-1, 2), edge_scene[rows],
                                                  sub_j, sub_i, mode, damping, tol, budget - it)
            to_j[rows], to_i[rows] = sub_j, sub_i
            return it + used, delta, unconverged
    return budget, delta, len(starts)


# ---------------------------------------------------------------- exact inference by variable elimination
_MAX_TABLE = 4_000_000


def _min_degree_order(n: int, pairs: list[tuple[int, int]]) -> list[int]:
    nbrs = [set() for _ in range(n)]
    for a, b in pairs:
        nbrs[a].add(b)
        nbrs[b].add(a)
    order, alive = [], set(range(n))
    while alive:
        v = min(alive, key=lambda x: (len(nbrs[x] & alive), x))
        live = nbrs[v] & alive
        for a, b in itertools.combinations(live, 2):
            nbrs[a].add(b)
            nbrs[b].add(a)
        order.append(v)
        alive.remove(v)
    return order


def _scene_factors(unary: Array, pairwise: Array, edges: Ints) -> list[tuple[tuple[int, ...], Array]]:
    factors: list[tuple[tuple[int, ...], Array]] = [((v,), unary[v]) for v in range(len(unary))]
    for e, (a, b) in enumerate(edges):
        table = pairwise[e] if a < b else pairwise[e].T
        factors.append(((min(a, b), max(a, b)), table))
    return factors


def _combine(factors: list[tuple[tuple[int, ...], Array]], k: int) -> tuple[tuple[int, ...], Array]:
    union = tuple(sorted({v for vs, _ in factors for v in vs}))
    if k ** len(union) > _MAX_TABLE:
        raise InferenceError(f"exact inference would build a table of {k}^{len(union)} entries; the graph is too "
                             "densely connected for variable elimination. Use inference='bp' or 'icm'")
    total = np.zeros((k,) * len(union))
    for vs, table in factors:
        shape = [k if v in vs else 1 for v in union]
        total = total + table.reshape(shape)
    return union, total


def _eliminate(factors: list[tuple[tuple[int, ...], Array]], order: list[int], k: int, mode: str) -> tuple[float, list]:
    traces = []
    for v in order:
        involved = [f for f in factors if v in f[0]]
        factors = [f for f in factors if v not in f[0]]
        union, table = _combine(involved, k)
        axis = union.index(v)
        if mode == "max":
            traces.append((v, union, np.argmax(table, axis=axis)))
            reduced = table.max(axis=axis)
        else:
            reduced = logsumexp(table, axis=axis)
        factors.append((tuple(u for u in union if u != v), reduced))
    return float(sum(np.sum(t) for _, t in factors)), traces


def _scene_slices(n: int, edges: Ints, node_ptr: Ints | None):
    node_ptr = np.array([0, n]) if node_ptr is None else node_ptr
    edge_scene = np.searchsorted(node_ptr, edges[:, 0], side="right") - 1 if len(edges) else np.zeros(0, np.int64)
    for s in range(len(node_ptr) - 1):
        lo, hi = int(node_ptr[s]), int(node_ptr[s + 1])
        sel = np.flatnonzero(edge_scene == s)
        yield lo, hi, sel, edges[sel] - lo


def exact_map(unary: Array, pairwise: Array, edges: Ints, *, node_ptr: Ints | None = None) -> Ints:
    """The most probable labelling of each scene, exactly, by max-product variable elimination (min-degree order)."""
    n, k = unary.shape
    labels = np.zeros(n, dtype=np.int64)
    for lo, hi, sel, local in _scene_slices(n, edges, node_ptr):
        factors = _scene_factors(unary[lo:hi], pairwise[sel], local)
        order = _min_degree_order(hi - lo, [tuple(e) for e in local.tolist()])
        _, traces = _eliminate(factors, order, k, "max")
        value: dict[int, int] = {}
        for v, union, arg in reversed(traces):
            index = tuple(value[u] for u in union if u != v)
            value[v] = int(arg[index]) if index else int(arg)
        labels[lo:hi] = [value[v] for v in range(hi - lo)]
    return labels


def exact_marginals(unary: Array, pairwise: Array, edges: Ints, *, node_ptr: Ints | None = None) -> Array:
    """Exact per-node marginals of each scene by sum-product variable elimination (one elimination per node)."""
    n, k = unary.shape
    out = np.zeros((n, k))
    for lo, hi, sel, local in _scene_slices(n, edges, node_ptr):
        factors = _scene_factors(unary[lo:hi], pairwise[sel], local)
        pairs = [tuple(e) for e in local.tolist()]
        for q in range(hi - lo):
            order = [v for v in _min_degree_order(hi - lo, pairs) if v != q]
            remaining_factors = factors
            for v in order:
                involved = [f for f in remaining_factors if v in f[0]]
                remaining_factors = [f for f in remaining_factors if v not in f[0]]
                union, table = _combine(involved, k)
                remaining_factors.append((tuple(u for u in union if u != v), logsumexp(table, axis=union.index(v))))
            _, table = _combine(remaining_factors, k)
            out[lo + q] = np.exp(table - logsumexp(table))
    return out
