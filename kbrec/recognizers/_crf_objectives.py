"""The CRF's training objectives on standardised arrays: the unary likelihood, and the pseudo-likelihood of the
pairwise part (alone, the unary scores fixed, or jointly with the unary part as published), with their gradients.

Shapes: ``n`` nodes, ``k`` classes, ``fu`` shared unary columns, ``fc`` class-feature columns, ``e`` edges, ``fp``
pairwise columns. Parameters travel as one flat vector; :class:`Layout` cuts it into weights.

An edge is read both ways: its score in classes (l, m) is ``theta_lm . h(x_i, x_j) + theta_ml . h(x_j, x_i) + B_lm +
B_ml``, the same whichever of its two objects a scene lists first (see :func:`pairwise_table`). Where a feature
read from j is +- its reading from i (most are), the second reading folds into the first one's weights, so that
an edge costs what a one-sided edge costs; only the others are read twice.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["Design", "Layout", "Objective", "edge_parity", "fold_reverse", "pairwise_table", "pseudo_likelihood",
           "unary_scores"]

Objective = Callable[[NDArray[np.float64]], tuple[float, NDArray[np.float64]]]


@dataclass(frozen=True)
class Design:
    """A batch of scene graphs as the CRF sees it: standardised features, class features, confidences, edges."""

    xu: NDArray[np.float64]                # (n, fu)
    xc: NDArray[np.float64] | None         # (n, k, fc)
    xp: NDArray[np.float64]                # (e, fp): edge (i, j) read from i
    conf: NDArray[np.float64] | None       # (n, k): multiplied into the unary score, or added ('log')
    conf_mode: str
    edges: NDArray[np.int64]               # (e, 2)
    node_ptr: NDArray[np.int64]
    xp_reverse: NDArray[np.float64] | None = None  # (e, fp): the same edges read from j; None: as xp (symmetric)

    @property
    def xr(self) -> NDArray[np.float64]:
        return self.xp if self.xp_reverse is None else self.xp_reverse

    def select(self, keep: NDArray[np.bool_]) -> Design:
        """The scenes where ``keep`` (n_scenes,) is True, renumbered."""
        sizes = np.diff(self.node_ptr)
        node_keep = np.repeat(keep, sizes)
        index = np.cumsum(node_keep) - 1
        edge_keep = node_keep[self.edges[:, 0]] if len(self.edges) else np.zeros(0, bool)
        return Design(self.xu[node_keep], None if self.xc is None else self.xc[node_keep], self.xp[edge_keep],
                      None if self.conf is None else self.conf[node_keep], self.conf_mode,
                      index[self.edges[edge_keep]].reshape(-1, 2), np.concatenate([[0], np.cumsum(sizes[keep])]).astype(np.int64),
                      None if self.xp_reverse is None else self.xp_reverse[edge_keep])


@dataclass(frozen=True)
class Layout:
    """Where each weight lives in the flat parameter vector: unary w (k, fu), v (k, fc), b (k); pairwise
    theta (k, k, fp), B (k, k)."""

    k: int
    fu: int
    fc: int
    fp: int

    @property
    def n_unary(self) -> int:
        return self.k * (self.fu + self.fc + 1)

    @property
    def n_pairwise(self) -> int:
        return self.k * self.k * (self.fp + 1)

    def unary(self, x: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        k, fu, fc = self.k, self.fu, self.fc
        return x[:k * fu].reshape(k, fu), x[k * fu:k * (fu + fc)].reshape(k, fc), x[k * (fu + fc):self.n_unary]

    def pairwise(self, x: NDArray) -> tuple[NDArray, NDArray]:
        k, fp = self.k, self.fp
        return x[:k * k * fp].reshape(k, k, fp), x[k * k * fp:].reshape(k, k)


def unary_scores(d: Design, w: NDArray, v: NDArray, b: NDArray) -> NDArray[np.float64]:
    """phi_i(l) = (w_l . xu_i + v_l . xc_il + b_l), times the confidence c_i(l) (or plus log c_i(l))."""
    base = d.xu @ w.T + b
    if d.xc is not None and d.xc.shape[2]:
        base = base + np.einsum("nlc,lc->nl", d.xc, v)
    if d.conf is None:
        return base
    return base + d.conf if d.conf_mode == "log" else base * d.conf


def edge_parity(xp: NDArray, xr: NDArray) -> NDArray[np.float64]:
    """Per pairwise column, how the edges' reading from j relates to their reading from i: +1 the same (a distance,
    a contact), -1 its negative (a signed height difference, a log ratio), 0 neither (an offset seen from one
    object's side of the table). Where every column is +1 or -1, ``theta_ml . h(x_j, x_i)`` folds into the first
    reading's weights, and an edge costs what a one-sided edge costs."""
    tolerance = 1e-9 * (1.0 + np.abs(xp))
    same = np.all(np.abs(xr - xp) <= tolerance, axis=0)
    negative = np.all(np.abs(xr + xp) <= tolerance, axis=0) & ~same
    return np.where(same, 1.0, np.where(negative, -1.0, 0.0))


def fold_reverse(t: NDArray, parity: NDArray[np.float64]) -> NDArray:
    """``theta_lm + parity * theta_ml`` per column: the weights of the first reading that also carry the second one
    where it is +-the first (self-adjoint, so it maps gradients the same way)."""
    return t + parity * np.swapaxes(t, 0, 1)


def pairwise_table(xp: NDArray, xr: NDArray, t: NDArray, bb: NDArray, dtype: type = np.float64) -> NDArray:
    """psi_e(l, m) of every edge, shape (e, k, k), from its features read from each end (``xp`` from i, ``xr``
    from j) and the (tied) weights ``t`` (k, k, fp) and biases ``bb`` (k, k): symmetric under swapping the edge's
    ends together with the classes, so no edge's score depends on which object came first."""
    k = len(bb)
    parity = edge_parity(xp, xr)
    one_sided = np.flatnonzero(parity == 0)
    weights = fold_reverse(t, parity)
    if len(one_sided):  # their reading from j as further columns, weighted by theta_ml: one product for both
        xp = np.concatenate([xp, xr[:, one_sided]], axis=1)
        weights = np.concatenate([weights, np.swapaxes(t, 0, 1)[:, :, one_sided]], axis=2)
    table = (xp.astype(dtype, copy=False) @ weights.reshape(k * k, -1).astype(dtype).T).reshape(-1, k, k)
    table += (bb + bb.T).astype(dtype)  # in place: a second (e, k, k) array costs more than the product
    return table


def pseudo_likelihood(d: Design, y: NDArray[np.int64], layout: Layout, *, free: str, tie: Callable[[NDArray], NDArray],
                      l2_unary: float, l2_pairwise: float, fixed_unary: NDArray | None = None) -> Objective:
    """The penalised negative pseudo-log-likelihood (mean over nodes) and its gradient in the ``free`` parameters.

    ``free='unary'``: the unary weights, no edges (the exact likelihood of a model without context). ``'pairwise'``:
    the pairwise weights, the unary ones fixed at ``fixed_unary``. ``'all'``: both (the published joint training).
    """
    if free not in ("unary", "pairwise", "all"):
        raise ValueError(f"free not supported: {free!r}")
    k, n = layout.k, len(y)
    onehot = np.eye(k)[y]
    use_edges = free != "unary" and len(d.edges) > 0
    e = len(d.edges) if use_edges else 0
    parity = edge_parity(d.xp, d.xr)
    one_sided = np.flatnonzero(parity == 0)  # their reading from j enters on its own; the others fold
    if use_edges:
        ei, ej, xp, xr = d.edges[:, 0], d.edges[:, 1], d.xp, d.xr[:, one_sided]
        src = sp.csr_matrix((np.ones(e), (ei, np.arange(e))), shape=(n, e))
        dst = sp.csr_matrix((np.ones(e), (ej, np.arange(e))), shape=(n, e))
        by_dst = [np.flatnonzero(y[ej] == m) for m in range(k)]
        by_src = [np.flatnonzero(y[ei] == m) for m in range(k)]
    constant = None
    if free == "pairwise":
        constant = unary_scores(d, *layout.unary(fixed_unary))

    def objective(x: NDArray) -> tuple[float, NDArray]:
        if free == "pairwise":
            cond, t_free, bb_free = constant, *layout.pairwise(x)
        else:
            w, v, b = layout.unary(x)
            cond = unary_scores(d, w, v, b)
            t_free, bb_free = layout.pairwise(x[layout.n_unary:]) if free == "all" else (None, None)
        if use_edges:
            tied, bb = tie(t_free), tie(bb_free)
            t, t_os, bb = fold_reverse(tied, parity), tied[:, :, one_sided], bb + bb.T
            a_src, a_dst = np.zeros((e, k)), np.zeros((e, k))
            for m in range(k):  # psi_e(l, y_j) for i's conditional and psi_e(y_i, l) for j's, by the fixed label
                if len(by_dst[m]):
                    a_src[by_dst[m]] = xp[by_dst[m]] @ t[:, m, :].T + bb[:, m]
                    if len(one_sided):  # theta_{y_j l} . h(x_j, x_i)
                        a_src[by_dst[m]] += xr[by_dst[m]] @ t_os[m, :, :].T
                if len(by_src[m]):
                    a_dst[by_src[m]] = xp[by_src[m]] @ t[m, :, :].T + bb[m, :]
                    if len(one_sided):  # theta_{l y_i} . h(x_j, x_i)
                        a_dst[by_src[m]] += xr[by_src[m]] @ t_os[:, m, :].T
            cond = cond + src @ a_src + dst @ a_dst
        # log Z and the conditionals from one exp (scipy's logsumexp validates its input and exponentiates again:
        # it was a third of the training time)
        top = cond.max(axis=1, keepdims=True)
        p = np.exp(cond - top)
        total = p.sum(axis=1, keepdims=True)
        log_z = top[:, 0] + np.log(total[:, 0])
        loss = float(np.sum(log_z - cond[np.arange(n), y])) / n
        r = (p / total - onehot) / n
        grads = []
        if free != "pairwise":
            r_unary = r if d.conf is None or d.conf_mode == "log" else r * d.conf
            gw = r_unary.T @ d.xu + l2_unary * w
            gv = (np.einsum("nl,nlc->lc", r_unary, d.xc) if d.xc is not None and d.xc.shape[2] else np.zeros_like(v))
            gv = gv + l2_unary * v
            loss += 0.5 * l2_unary * float(np.sum(w * w) + np.sum(v * v))
            grads += [gw.ravel(), gv.ravel(), r_unary.sum(axis=0)]
        if free != "unary":
            gt, gbb = np.zeros((k, k, layout.fp)), np.zeros((k, k))
            if use_edges:
                ri, rj = r[ei], r[ej]
                g_os = np.zeros((k, k, len(one_sided)))  # by psi_e(l, m), of the reading from j
                for m in range(k):
                    if len(by_dst[m]):
                        gt[:, m, :] += ri[by_dst[m]].T @ xp[by_dst[m]]
                        gbb[:, m] += ri[by_dst[m]].sum(axis=0)
                        g_os[:, m, :] += ri[by_dst[m]].T @ xr[by_dst[m]]
                    if len(by_src[m]):
                        gt[m, :, :] += rj[by_src[m]].T @ xp[by_src[m]]
                        gbb[m, :] += rj[by_src[m]].sum(axis=0)
                        g_os[m, :, :] += rj[by_src[m]].T @ xr[by_src[m]]
                gt, gbb = fold_reverse(gt, parity), gbb + gbb.T
                gt[:, :, one_sided] += np.swapaxes(g_os, 0, 1)  # psi_e(l, m) holds theta_ml . h(x_j, x_i)
            gt = tie(gt) + l2_pairwise * t_free
            gbb = tie(gbb) + l2_pairwise * bb_free
            loss += 0.5 * l2_pairwise * float(np.sum(t_free * t_free) + np.sum(bb_free * bb_free))
            grads += [gt.ravel(), gbb.ravel()]
        return loss, np.concatenate(grads)

    return objective
