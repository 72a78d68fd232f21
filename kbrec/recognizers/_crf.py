"""The CRF recogniser: a log-linear conditional random field over scene graphs.

Sign convention: the model learns log-potentials (scores). The unary score of node i in class l is
``phi_i(l) = w_l . f(x_i) + v_l . g_l(x_i) + b_l``, where ``g_l`` are the class features that speak about class l
alone (how far the object is from l's typical values, in the ontology representation), and the pairwise score of
edge (i, j) in classes (l, m) is ``psi_ij(l, m) = theta_lm . h(x_i, x_j) + theta_ml . h(x_j, x_i) + B_lm + B_ml``
(B is the co-occurrence bias): each edge is read from both ends, so that no score depends on the order in which a
scene lists its objects (a file that lists walls last would otherwise teach the model that order).
The energy is minus their sum and ``P(y | x) = exp(sum phi + sum psi) / Z``, so MAP maximises the scores.

With ``cooccurrence="stated"`` B is not learned: ``B_lm + B_ml = s * A_lm``, the ontology's neighbour affinities A
(``kbrec:neighbourAffinity``, log ratios of how often two classes are neighbours to chance, which ``kbrec refine``
estimates from labelled scenes) at a strength s chosen on held-out scenes, or on labelled scenes of the data the
model will meet (``recalibrate``). A CRF trained on synthetic scenes then takes which classes stand together from
the knowledge base rather than from the synthetic rooms' layout.

With local-recogniser confidences ``c_i``, ``confidence="multiply"`` is the published Eq. 6:
``phi_i(l) = (w_l . f(x_i) + ... + b_l) * c_i(l)``; ``confidence="log"`` adds ``log c_i(l)`` as a weight-free term.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from kbrec._errors import ModelFileError
from kbrec._random import RandomState, check_random_state
from kbrec.features import GraphFeatures, data_affinity, neighbour_counts
from kbrec.recognizers._crf_fit import (L2_PAIRWISE_GRID, L2_UNARY_GRID, Selection, choose_strength, fit_temperature,
                                        lbfgs, validation_folds, warn_lbfgs)
from kbrec.recognizers._crf_objectives import Design, Layout, pairwise_table, pseudo_likelihood, unary_scores
from kbrec.recognizers._inference import exact_map, exact_marginals, icm, loopy_bp
from kbrec.recognizers._estimator import ModelFileEstimator
from kbrec.recognizers.model_file import float_array, names
from kbrec.recognizers._preprocess import Standardizer
from kbrec.recognizers._validation import check_graphs, check_params, check_reverse_features

__all__ = ["CRFRecognizer", "Inference"]

_EPS = 1e-6
_Z_LIMIT = 1e6  # standard deviations; see CRFRecognizer._design
_PUBLISHED_L2 = 1e-3  # the fixed strengths of the published joint training


def _reverse(graphs: GraphFeatures) -> NDArray[np.float64]:
    """The edges' features read from their other end; the same features where the graphs say they are symmetric."""
    return graphs.edge_features if graphs.reverse_edge_features is None else graphs.reverse_edge_features


@dataclass(frozen=True)
class Inference:
    """A batch's recognition: MAP labels (-1 where rejected as unknown), calibrated marginals, how far each node is
    from each class (``CRFRecognizer.class_atypicality``; NaN without class features), and how many scenes' belief
    propagation did not converge (of those with context edges)."""

    labels: NDArray[np.int64]
    probabilities: NDArray[np.float64]
    class_atypicality: NDArray[np.float64]
    unconverged_scenes: int
    scenes_with_edges: int

    @property
    def atypicality(self) -> NDArray[np.float64]:
        """How far each node is from the class it fits best (``CRFRecognizer.atypicality``)."""
        return self.class_atypicality.min(axis=1)


class CRFRecognizer(ModelFileEstimator):
    """Conditional random field over scene graphs, trained in stages or, as published, jointly by pseudo-likelihood.

    Parameters
    ----------
    inference : {'bp', 'icm', 'exact'}, default='bp'
        MAP inference for ``predict``: max-product loopy BP, ICM (the published method), or exact variable
        elimination (small graphs). ``predict_proba`` uses sum-product BP, or exact marginals with 'exact'.
    training : {'staged', 'joint'}, default='staged'
        'staged' fits the unary part first, then the pairwise part on top of it, each with its regularisation
        chosen on held-out scenes (see ``_crf_fit``); 'joint' is the published single pseudo-likelihood fit.
    tying : {'full', 'symmetric', 'diagonal'}, default='full'
        Pairwise weights per ordered class pair, shared by (l, m) and (m, l), or only for equal classes.
    confidence : {'multiply', 'log', 'features', 'ignore'}, default='multiply'
        How local-recogniser confidences enter the unary factor (see the module docstring); 'features' learns how
        far to trust them: each class's log-confidence is a feature of its own score and of every other's.
    context : {'auto', 'always', 'none'}, default='auto'
        Staged training: 'auto' keeps the pairwise part only when it beats the unary part alone on held-out scenes
        (``selection_`` says which way it went), 'always' keeps it, 'none' trains the unary part only.
    cooccurrence : {'learned', 'stated'}, default='learned'
        Where the co-occurrence bias B comes from: 'learned' from the training scenes (the published method);
        'stated' from the ontology's neighbour affinities (``GraphFeatures.class_affinity``), at a strength
        chosen on held-out training scenes and refitted by ``recalibrate`` on labelled scenes of the data the
        model will meet (staged training only; the pairwise features' weights are still learned, without a bias,
        and ``recalibrate`` keeps them only where the labelled scenes find them worth it).
    l2_unary, l2_pairwise : float or 'auto', default='auto'
        L2 strengths on the unary weights and on the pairwise weights and biases (the loss is the mean over nodes).
        'auto' chooses them on held-out scenes (staged training; the published 1e-3 with joint training).
    max_iter : int, default=300
        L-BFGS-B iterations per fit.
    calibrate : bool, default=True
        Fit a temperature on the held-out scenes' marginals, so that the probabilities mean what they say.
    reject : bool, default=False
        ``predict`` returns -1 (unknown) for a node that fits no class: one of each class's properties is farther
        from its typical value than ``reject_quantile`` of the class's training objects stray (needs class features;
        see ``atypicality``).
    reject_quantile : float, default=0.995
    icm_restarts : int, default=0
        Random restarts of ICM after the first run from the unary argmax; each scene keeps its best labelling.
    bp_damping : float, default=0.25
        Weight of the old message in each update.
    bp_tol : float, default=1e-3
        A scene stops when no log-message changes by more than this.
    bp_max_iter : int, default=100
    random_state : int, Generator or None, default=None
        Seeds the validation folds and ICM's restarts.

    Attributes
    ----------
    classes_ : tuple of str
    unary_names_, pairwise_names_, class_feature_names_ : tuple of str
    representation_ : str
    unary_weights_ : ndarray of shape (n_classes, n_unary_columns)
    class_weights_ : ndarray of shape (n_classes, n_class_features)
    unary_bias_ : ndarray of shape (n_classes,)
    pairwise_weights_ : ndarray of shape (n_classes, n_classes, n_pairwise_columns)
    pairwise_bias_ : ndarray of shape (n_classes, n_classes)
    temperature_ : float
    affinity_ : ndarray of shape (n_classes, n_classes)
        The stated neighbour affinities the model was trained with (zeros with ``cooccurrence='learned'``).
    affinity_strength_ : float
        Their strength s (``pairwise_bias_ = s * affinity_ / 2``; 0 with ``cooccurrence='learned'``).
    atypicality_scale_ : ndarray of shape (n_classes, n_properties)
        How far each class's training objects stray from its typical values (see ``atypicality``).
    selection_ : Selection
        What validation chose and saw (``selection_.summary()``).
    n_iter_ : int

    Model files: ``save(path, *, domain=None, feature_set=None)`` and ``CRFRecognizer.load(path, *, domain=None)``
    (:class:`~kbrec.recognizers.ModelFileEstimator`).
    """

    _constraints = {
        "inference": {"bp", "icm", "exact"},
        "training": {"staged", "joint"},
        "context": {"auto", "always", "none"}, "cooccurrence": {"learned", "stated"},
        "tying": {"full", "symmetric", "diagonal"},
        "confidence": {"multiply", "log", "features", "ignore"},
        "l2_unary": [{"auto"}, (0.0, None)], "l2_pairwise": [{"auto"}, (0.0, None)], "max_iter": (1, None),
        "calibrate": {True, False}, "reject": {True, False}, "reject_quantile": (0.5, 1.0),
        "icm_restarts": (0, None), "bp_damping": (0.0, 0.999), "bp_tol": (0.0, None), "bp_max_iter": (1, None),
    }
    _kind, _what, _domain_check = "crf", "a CRF", "features"
    _fitted = ("classes_", "unary_names_", "pairwise_names_", "class_feature_names_", "representation_",
               "unary_scaler_", "pairwise_scaler_", "unary_weights_", "class_weights_", "unary_bias_",
               "pairwise_weights_", "pairwise_bias_", "temperature_", "atypicality_scale_", "affinity_",
               "affinity_strength_")

    def __init__(self, inference: str = "bp", *, training: str = "staged", context: str = "auto",
                 cooccurrence: str = "learned", tying: str = "full", confidence: str = "multiply",
                 l2_unary: float | str = "auto", l2_pairwise: float | str = "auto", max_iter: int = 300,
                 calibrate: bool = True, reject: bool = False, reject_quantile: float = 0.995,
                 icm_restarts: int = 0, bp_damping: float = 0.25, bp_tol: float = 1e-3, bp_max_iter: int = 100,
                 random_state: RandomState = None) -> None:
        self.inference = inference
        self.training = training
        self.context = context
        self.cooccurrence = cooccurrence
        self.tying = tying
        self.confidence = confidence
        self.l2_unary = l2_unary
        self.l2_pairwise = l2_pairwise
        self.max_iter = max_iter
        self.calibrate = calibrate
        self.reject = reject
        self.reject_quantile = reject_quantile
        self.icm_restarts = icm_restarts
        self.bp_damping = bp_damping
        self.bp_tol = bp_tol
        self.bp_max_iter = bp_max_iter
        self.random_state = random_state


    # ------------------------------------------------------------------ design and potentials
    def _tie(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.tying == "symmetric":
            return 0.5 * (theta + np.swapaxes(theta, 0, 1))
        if self.tying == "diagonal":
            k = theta.shape[0]
            mask = np.eye(k).reshape((k, k) + (1,) * (theta.ndim - 2))
            return theta * mask
        return theta

    def _design(self, graphs: GraphFeatures) -> Design:
        """Standardised unary and pairwise features, class features and the confidence term.

        Features are clipped to +-``_Z_LIMIT`` standard deviations: further out they tell the CRF nothing more, and
        they would overflow the float32 potentials of approximate inference (NaN messages).
        """
        xu = np.clip(self.unary_scaler_.transform(graphs.unary_columns()), -_Z_LIMIT, _Z_LIMIT)
        xp, xr = self._edge_design(graphs)
        xc = graphs.class_features if self.class_feature_names_ else None
        k, n = len(self.classes_), len(xu)
        if self.confidence == "features":  # learned trust: log c(l) per class, and every class's, as features
            has = np.zeros(n, bool) if graphs.confidence is None else np.all(np.isfinite(graphs.confidence), axis=1)
            log_conf = np.zeros((n, k))
            normalised = self._normalised_confidence(graphs, n)
            if normalised is not None:
                log_conf[has] = np.log(normalised[has] + _EPS) - np.log(1.0 / k)  # 0: no confidence, or a uniform one
            xu = np.concatenate([xu, log_conf, has[:, None].astype(float)], axis=1)
            xc = np.concatenate([xc if xc is not None else np.zeros((n, k, 0)), log_conf[:, :, None]], axis=2)
            return Design(xu, xc, xp, None, self.confidence, graphs.edges, graphs.node_ptr, xr)
        return Design(xu, xc, xp, self._design_confidence(graphs, n), self.confidence, graphs.edges, graphs.node_ptr, xr)

    def _edge_design(self, graphs: GraphFeatures) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The standardised pairwise features of each edge read from i and from j (clipped as in ``_design``)."""
        return tuple(np.clip(self.pairwise_scaler_.transform(x), -_Z_LIMIT, _Z_LIMIT)  # type: ignore[return-value]
                     for x in (graphs.edge_features, _reverse(graphs)))

    def _normalised_confidence(self, graphs: GraphFeatures, n: int) -> NDArray[np.float64] | None:
        """Confidence vectors normalised to sum to 1 (1 for every class where a node has none); None without any."""
        if graphs.confidence is None or self.confidence == "ignore":
            return None
        k = len(self.classes_)
        conf = np.ones((n, k))
        has = np.all(np.isfinite(graphs.confidence), axis=1)
        c = np.clip(graphs.confidence[has], 0.0, None)
        total = c.sum(axis=1, keepdims=True)
        conf[has] = np.where(total > 0, c / np.where(total > 0, total, 1.0), 1.0 / k)
        return conf

    def _design_confidence(self, graphs: GraphFeatures, n: int) -> NDArray[np.float64] | None:
        """The confidence term of the unary score: the normalised confidence ('multiply'), its log ('log')."""
        conf = self._normalised_confidence(graphs, n)
        if conf is None or self.confidence != "log":
            return conf
        has = np.all(np.isfinite(graphs.confidence), axis=1)
        log_conf = np.zeros_like(conf)
        log_conf[has] = np.log(conf[has] + _EPS)
        return log_conf

    def _layout(self) -> Layout:
        k, extra = len(self.classes_), self.confidence == "features"
        return Layout(k, self.unary_scaler_.n_out + (k + 1 if extra else 0), len(self.class_feature_names_) + extra,
                      self.pairwise_scaler_.n_out)

    def _tables(self, d: Design, unary_x: NDArray, pairwise_x: NDArray,
                dtype: type = np.float64) -> tuple[NDArray, NDArray]:
        unary = unary_scores(d, *self._layout().unary(unary_x)).astype(dtype, copy=False)
        return unary, self._pairwise_table(d.xp, d.xr, pairwise_x, dtype)

    def _pairwise_table(self, xp: NDArray, xr: NDArray, pairwise_x: NDArray, dtype: type) -> NDArray:
        t, bb = self._layout().pairwise(pairwise_x)
        return pairwise_table(xp, xr, self._tie(t), self._tie(bb), dtype)

    def potentials(self, graphs: GraphFeatures, dtype: type = np.float64) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
        """Unary (n_nodes, n_classes) and pairwise (n_edges, n_classes, n_classes) log-potentials of a batch.

        Approximate inference uses ``float32`` tables: they halve the memory traffic that dominates it, and seven
        significant digits are far more than MAP labels and marginals need.
        """
        self._check_fitted()
        check_graphs(self, graphs)
        if self.confidence == "features":
            return self._tables(self._design(graphs), self._unary_x, self._pairwise_x, dtype)
        return self._fast_unary(graphs).astype(dtype, copy=False), self._pairwise_table(*self._edge_design(graphs),
                                                                                          self._pairwise_x, dtype)

    def _fast_unary(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        """The unary scores of a fitted model without building the standardised design: the standardisation is
        folded into the weights (a missing value is the training mean, so it adds nothing beyond its indicator),
        which saves a pass over the (n_nodes, n_columns) matrix; the same numbers as ``unary_scores`` of the
        design."""
        sc = self.unary_scaler_
        f = len(sc.mean)
        w = self.unary_weights_[:, :f] / sc.scale
        base = self.unary_bias_ - w @ sc.mean
        x = graphs.node_features
        u = x.shape[1]  # the node features; the class features follow them (finite and bounded: no clip needed)
        finite = np.isfinite(x)
        lo, hi = sc.mean[:u] - _Z_LIMIT * sc.scale[:u], sc.mean[:u] + _Z_LIMIT * sc.scale[:u]
        base = base + np.where(finite, np.clip(x, lo, hi), sc.mean[:u]) @ w[:, :u].T
        if f > u:
            cf = graphs.class_features
            base += cf.reshape(len(x), -1) @ w[:, u:].T
            base += np.einsum("nlc,lc->nl", cf, self.class_weights_)
        if len(sc.indicators):
            base += (~finite[:, sc.indicators]).astype(float) @ self.unary_weights_[:, f:].T
        conf = self._design_confidence(graphs, len(x))
        if conf is None:
            return base
        return base + conf if self.confidence == "log" else base * conf

    @property
    def _unary_x(self) -> NDArray:
        return np.concatenate([self.unary_weights_.ravel(), self.class_weights_.ravel(), self.unary_bias_])

    @property
    def _pairwise_x(self) -> NDArray:
        return np.concatenate([self.pairwise_weights_.ravel(), self.pairwise_bias_.ravel()])

    # ------------------------------------------------------------------ training
    def fit(self, graphs: GraphFeatures, labels: NDArray[np.int64] | None = None, *,
            groups: NDArray | None = None) -> CRFRecognizer:
        """Fit on labelled scene graphs (``labels`` default to ``graphs.labels``; every node must be labelled).

        ``groups`` (one key per scene, e.g. the room) keeps scenes that belong together in one validation fold.
        """
        check_params(self)
        y = np.asarray(graphs.labels if labels is None else labels, dtype=np.int64)
        if y.shape != (len(graphs.node_features),):
            raise ValueError(f"labels has shape {y.shape}, but the graphs have {len(graphs.node_features)} nodes")
        if np.any(y < 0):
            raise ValueError(f"{int(np.sum(y < 0))} of {len(y)} nodes have no label; pseudo-likelihood training needs "
                             "every node labelled (drop unlabelled scenes or label them)")
        k = len(graphs.class_names)
        if len(y) == 0 or k < 2:
            raise ValueError("fit needs at least one labelled node and two classes")
        if groups is not None and len(groups) != graphs.n_scenes:
            raise ValueError(f"groups has {len(groups)} entries, but the graphs have {graphs.n_scenes} scenes")
        check_reverse_features(graphs)
        if self.cooccurrence == "stated":
            if self.training != "staged":
                raise ValueError("cooccurrence='stated' takes the co-occurrence bias from the ontology and fits only "
                                 "its strength, which staged training does; use training='staged'")
            if self.context == "none" or self.tying == "diagonal":
                raise ValueError(f"cooccurrence='stated' is context between classes, which "
                                 f"{'context' if self.context == 'none' else 'tying'}={getattr(self, 'context' if self.context == 'none' else 'tying')!r} "
                                 "leaves out; use context='auto' and tying='full' or 'symmetric'")
            if graphs.class_affinity is None:
                raise ValueError("cooccurrence='stated' needs the ontology's neighbour affinities "
                                 "(kbrec:neighbourAffinity), and these graphs carry none: refine the ontology on "
                                 "labelled scenes (kbrec refine) or state them, or use cooccurrence='learned'")
            a = np.asarray(graphs.class_affinity, dtype=np.float64)
            if a.shape != (k, k) or not np.isfinite(a).all() or not np.allclose(a, a.T):
                raise ValueError(f"class_affinity must be a finite symmetric ({k}, {k}) matrix, one row and column per "
                                 f"class; got shape {a.shape}")
        self.affinity_ = (np.array(graphs.class_affinity, dtype=np.float64) if self.cooccurrence == "stated"
                          else np.zeros((k, k)))
        self.affinity_strength_ = 0.0
        self.classes_ = tuple(graphs.class_names)
        self.unary_names_ = tuple(graphs.unary_names)
        self.pairwise_names_ = tuple(graphs.pairwise_names)
        self.class_feature_names_ = tuple(graphs.class_feature_names) if graphs.class_features is not None else ()
        self.representation_ = graphs.representation
        self.unary_scaler_ = Standardizer.fit(graphs.unary_columns())
        self.pairwise_scaler_ = Standardizer.fit(np.concatenate([graphs.edge_features, _reverse(graphs)]))  # both ways
        with threadpool_limits(limits=1, user_api="blas"):  # see _fit's docstring
            return self._fit(graphs, y, groups)

    def _fit(self, graphs: GraphFeatures, y: NDArray[np.int64], groups: NDArray | None) -> CRFRecognizer:
        """The fit itself. BLAS runs on one thread here: training is thousands of small matrix products, on which
        OpenBLAS's worker threads spin more than they compute (a validated fit on 695 real objects took 34 s with
        two threads on this 2-core machine, 5.4 s with one)."""
        design = self._design(graphs)
        notes: list[str] = []
        rng = check_random_state(self.random_state)
        folds = validation_folds(graphs.node_ptr, groups, rng) if self._validates() else []
        if self.training == "joint":
            unary_x, pairwise_x, selection = self._fit_joint(design, y, folds, notes)
        else:
            unary_x, pairwise_x, selection = self._fit_staged(design, y, folds, notes)
        warn_lbfgs(notes)
        layout = self._layout()
        self.unary_weights_, self.class_weights_, self.unary_bias_ = layout.unary(unary_x)
        t, bb = layout.pairwise(pairwise_x)
        self.pairwise_weights_, self.pairwise_bias_ = self._tie(t), self._tie(bb)
        if selection.strength is not None:
            self.affinity_strength_ = selection.strength
            self.pairwise_bias_ = self._stated_bias(selection.strength)
        self.temperature_ = selection.temperature
        self.selection_ = selection
        self.atypicality_scale_ = (self._atypicality_scale(graphs, y) if self.class_feature_names_
                                   else np.zeros((len(self.classes_), 0)))
        return self

    def _validates(self) -> bool:
        return self.calibrate or (self.training == "staged" and "auto" in (self.l2_unary, self.l2_pairwise))

    def _fixed(self, name: str) -> float | None:
        value = getattr(self, name)
        return None if value == "auto" else float(value)

    def _fit_unary(self, d: Design, y: NDArray, l2: float, x0: NDArray | None, notes: list[str]) -> NDArray:
        layout = self._layout()
        objective = pseudo_likelihood(d, y, layout, free="unary", tie=self._tie, l2_unary=l2, l2_pairwise=0.0)
        x, self.n_iter_ = lbfgs(objective, np.zeros(layout.n_unary) if x0 is None else x0, self.max_iter,
                                f"unary part, L2 {l2:g}", notes)
        return x

    def _fit_pairwise(self, d: Design, y: NDArray, unary_x: NDArray, l2: float, x0: NDArray | None,
                      notes: list[str]) -> NDArray:
        layout = self._layout()
        objective = pseudo_likelihood(d, y, layout, free="pairwise", tie=self._tie, l2_unary=0.0, l2_pairwise=l2,
                                      fixed_unary=unary_x)
        bounds = None
        if self.cooccurrence == "stated":  # the bias is the ontology's, not learned: held at 0 while theta is fitted
            n_theta = layout.n_pairwise - layout.k * layout.k
            if n_theta == 0:  # no pairwise features: nothing to learn
                return np.zeros(layout.n_pairwise)
            bounds = [(None, None)] * n_theta + [(0.0, 0.0)] * (layout.k * layout.k)
        x, n_iter = lbfgs(objective, np.zeros(layout.n_pairwise) if x0 is None else x0, self.max_iter,
                          f"pairwise part, L2 {l2:g}", notes, bounds)
        self.n_iter_ += n_iter
        return x

    def _predict_design(self, d: Design, unary_x: NDArray, pairwise_x: NDArray) -> tuple[NDArray, NDArray]:
        """MAP labels and log-marginals of a design with the given weights (for validation)."""
        return self._predict_tables(*self._tables(d, unary_x, pairwise_x, np.float32), d.edges, d.node_ptr)

    def _predict_tables(self, unary: NDArray, pairwise: NDArray, edges: NDArray,
                        node_ptr: NDArray) -> tuple[NDArray, NDArray]:
        """MAP labels and BP's log-marginals of given potentials."""
        labels = self._map(unary, pairwise, edges, node_ptr)
        beliefs = loopy_bp(unary, pairwise, edges, mode="sum", damping=self.bp_damping, tol=self.bp_tol,
                           max_iter=self.bp_max_iter, node_ptr=node_ptr, warn=False).beliefs
        return labels, np.log(np.maximum(beliefs.astype(np.float64), 1e-300))

    def _plus_stated(self, pairwise: NDArray, strength: float) -> NDArray:
        """A pairwise table without bias plus the stated bias at ``strength``, as ``pairwise_table`` adds a bias."""
        bias = self._stated_bias(strength)
        return pairwise + (bias + bias.T).astype(pairwise.dtype)

    def _fit_staged(self, d: Design, y: NDArray, folds: list, notes: list[str]) -> tuple[NDArray, NDArray, Selection]:
        layout = self._layout()
        zero_pairwise = np.zeros(layout.n_pairwise)
        fixed_u, fixed_p = self._fixed("l2_unary"), self._fixed("l2_pairwise")
        has_context = len(d.edges) > 0 and self.context != "none"
        if not folds:
            l2u = fixed_u if fixed_u is not None else _PUBLISHED_L2
            unary_x = self._fit_unary(d, y, l2u, None, notes)
            l2p = fixed_p if fixed_p is not None else _PUBLISHED_L2
            pairwise_x = self._fit_pairwise(d, y, unary_x, l2p, None, notes) if has_context else zero_pairwise
            selection = Selection(l2u, l2p if has_context else None)
            if self.cooccurrence == "stated":
                selection.strength = 0.0
                selection.strength_chosen_on = "not chosen: no held-out scenes; recalibrate on labelled scenes"
            return unary_x, pairwise_x, selection
        u_grid = (fixed_u,) if fixed_u is not None else L2_UNARY_GRID
        p_grid = (fixed_p,) if fixed_p is not None else L2_PAIRWISE_GRID
        u_hits = {l2: 0 for l2 in u_grid}
        p_hits = {l2: 0 for l2 in p_grid}
        held_total, fold_unary = 0, []
        for held in folds:
            train, test = d.select(~held), d.select(held)
            y_train, y_test = y[np.repeat(~held, np.diff(d.node_ptr))], y[np.repeat(held, np.diff(d.node_ptr))]
            x, chain = None, {}
            for l2 in u_grid:  # strongest first, each from the previous weights
                x = self._fit_unary(train, y_train, l2, x, notes)
                chain[l2] = x
                u_hits[l2] += int(np.sum(np.argmax(unary_scores(test, *layout.unary(x)), axis=1) == y_test))
            fold_unary.append((train, test, y_train, y_test, chain))
            held_total += len(y_test)
        unary_accuracy = {l2: hits / held_total for l2, hits in u_hits.items()}
        l2u = max(u_grid, key=lambda l2: (unary_accuracy[l2], l2))  # ties: the stronger regularisation
        selection = Selection(l2u, None, folds=len(folds), unary_accuracy=unary_accuracy)
        held_logits, held_labels, best = [], [], None
        if has_context:
            per_fold = []
            for train, test, y_train, y_test, chain in fold_unary:
                x, results = None, {}
                for l2 in p_grid:
                    x = self._fit_pairwise(train, y_train, chain[l2u], l2, x, notes)
                    labels, log_beliefs = self._predict_design(test, chain[l2u], x)
                    p_hits[l2] += int(np.sum(labels == y_test))
                    results[l2] = (log_beliefs, x)
                per_fold.append(results)
            context_accuracy = {l2: hits / held_total for l2, hits in p_hits.items()}
            selection.context_accuracy = context_accuracy
            best = max(p_grid, key=lambda l2: (context_accuracy[l2], l2))
            if fixed_p is not None or self.context == "always" or context_accuracy[best] > unary_accuracy[l2u]:
                selection.l2_pairwise = best
                held_logits = [results[best][0] for results in per_fold]
        if not held_logits:  # no context: the unary scores are the model's log-marginals
            held_logits = [unary_scores(test, *layout.unary(chain[l2u])) for _, test, _, _, chain in fold_unary]
        held_labels = [y_test for _, _, _, y_test, _ in fold_unary]
        if self.calibrate:
            selection.temperature = fit_temperature(np.concatenate(held_logits), np.concatenate(held_labels))
        if self.cooccurrence == "stated":
            fold_pairwise = [results[selection.l2_pairwise][1] if selection.context_pays else zero_pairwise
                             for results in per_fold] if has_context else [zero_pairwise] * len(fold_unary)

            tables = [(test, self._tables(test, chain[l2u], self._with_bias(x, 0.0), np.float32))
                      for (_, test, _, _, chain), x in zip(fold_unary, fold_pairwise)]  # once: only the bias varies

            def held_out(strength: float) -> tuple[NDArray, NDArray]:
                runs = [self._predict_tables(unary, self._plus_stated(pairwise, strength), test.edges, test.node_ptr)
                        for test, (unary, pairwise) in tables]
                return np.concatenate([r[0] for r in runs]), np.concatenate([r[1] for r in runs])

            strength, temperature, accuracy, losses = choose_strength(held_out, np.concatenate(held_labels))
            selection.strength, selection.strength_accuracy, selection.strength_loss = strength, accuracy, losses
            selection.strength_chosen_on = "chosen on held-out training scenes"
            if self.calibrate:
                selection.temperature = temperature
        unary_x = self._fit_unary(d, y, l2u, fold_unary[0][4][l2u], notes)
        pairwise_x = zero_pairwise
        if selection.context_pays:
            pairwise_x = self._fit_pairwise(d, y, unary_x, selection.l2_pairwise, None, notes)
        return unary_x, pairwise_x, selection

    def _stated_bias(self, strength: float) -> NDArray[np.float64]:
        """B with ``B_lm + B_ml = strength * A_lm`` (A the stated affinities, symmetric)."""
        return 0.5 * strength * self.affinity_

    def _with_bias(self, pairwise_x: NDArray, strength: float) -> NDArray:
        """Pairwise weights with their bias replaced by the stated one at ``strength``."""
        k = len(self.classes_)
        out = pairwise_x.copy()
        out[len(out) - k * k:] = self._stated_bias(strength).ravel()
        return out

    def _fit_joint(self, d: Design, y: NDArray, folds: list, notes: list[str]) -> tuple[NDArray, NDArray, Selection]:
        layout = self._layout()
        l2u = _PUBLISHED_L2 if self.l2_unary == "auto" else float(self.l2_unary)
        l2p = _PUBLISHED_L2 if self.l2_pairwise == "auto" else float(self.l2_pairwise)

        def fit_all(design: Design, labels: NDArray) -> NDArray:
            objective = pseudo_likelihood(design, labels, layout, free="all", tie=self._tie, l2_unary=l2u,
                                          l2_pairwise=l2p)
            x, self.n_iter_ = lbfgs(objective, np.zeros(layout.n_unary + layout.n_pairwise), self.max_iter,
                                    "joint pseudo-likelihood", notes)
            return x

        selection = Selection(l2u, l2p)
        if self.calibrate and folds:
            held = folds[0]
            nodes = np.repeat(held, np.diff(d.node_ptr))
            x = fit_all(d.select(~held), y[~nodes])
            _, log_beliefs = self._predict_design(d.select(held), x[:layout.n_unary], x[layout.n_unary:])
            selection.temperature, selection.folds = fit_temperature(log_beliefs, y[nodes]), 1
        x = fit_all(d, y)
        return x[:layout.n_unary], x[layout.n_unary:], selection

    def _atypicality_scale(self, graphs: GraphFeatures, y: NDArray) -> NDArray[np.float64]:
        """Per class and property, the ``reject_quantile`` of the training objects' deviations |z| from their own
        class's typical value: how far the class's genuine members stray (for a box whose dominant face can flip, a
        typical orientation's deviation is large, and the scale says so)."""
        z = self._deviations(graphs)
        k = len(self.classes_)
        scale = np.full((k, z.shape[2]), np.inf)
        for c in range(k):
            members = z[y == c, c, :]
            if len(members):
                scale[c] = np.maximum(np.quantile(members, self.reject_quantile, axis=0), 1.0)
        return scale

    def _deviations(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        """Per node, class and property, |z|: how many of the class's deviations the object is from its typical
        value (``sqrt(exp(log(1 + z^2)) - 1)`` of the class features; 0 where the class states no value)."""
        distance_columns = [i for i, n in enumerate(self.class_feature_names_) if n.endswith(":distance")]
        with np.errstate(over="ignore"):
            return np.sqrt(np.expm1(graphs.class_features[:, :, distance_columns]))

    # ------------------------------------------------------------------ prediction
    def _map(self, unary: NDArray, pairwise: NDArray, edges: NDArray, node_ptr: NDArray,
             method: str | None = None) -> NDArray[np.int64]:
        method = method or self.inference
        if method == "exact":
            return exact_map(unary.astype(np.float64), pairwise.astype(np.float64), edges, node_ptr=node_ptr)
        if method == "icm":
            return icm(unary, pairwise, edges, node_ptr=node_ptr, restarts=self.icm_restarts,
                       random_state=self.random_state)[0]
        return loopy_bp(unary, pairwise, edges, mode="max", damping=self.bp_damping, tol=self.bp_tol,
                        max_iter=self.bp_max_iter, node_ptr=node_ptr, warn=False).labels

    @staticmethod
    def _distance_temperature(atypical: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per node, how much more to soften its probabilities: 1 within the training objects' range, and in
        proportion to how much farther than that the node is from every class (an object many deviations from every
        typical value gets no p = 1.00: the model has seen nothing like it)."""
        return np.where(np.isfinite(atypical), np.maximum(atypical, 1.0), 1.0)

    def atypicality(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        """Per node, how far it is from the class it fits best, in that class's own scale: for each class the
        largest of its properties' deviations |z|, each divided by how far the class's training objects stray
        (``atypicality_scale_``), and the least of these over the classes. Above 1 the object fits no class as well
        as nearly all training objects fit theirs (NaN without class features)."""
        return self.class_atypicality(graphs).min(axis=1)

    def class_atypicality(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        """Per node and class, how far the node is from the class (shape (n_nodes, n_classes)): the largest of the
        class's property deviations |z|, each divided by how far the class's training objects stray (NaN without
        class features). The nearest classes of an object that fits none, and by how much it misses them."""
        self._check_fitted()
        check_graphs(self, graphs)
        if not self.class_feature_names_:
            return np.full((len(graphs.node_features), len(self.classes_)), np.nan)
        return (self._deviations(graphs) / self.atypicality_scale_[None]).max(axis=2)

    def infer(self, graphs: GraphFeatures) -> Inference:
        """Labels, calibrated marginals, atypicality and BP's convergence for a batch, in one pass."""
        unary, pairwise = self.potentials(graphs, np.float64 if self.inference == "exact" else np.float32)
        labels = self._map(unary, pairwise, graphs.edges, graphs.node_ptr)
        probabilities, per_class, unconverged = self._marginals(graphs, unary, pairwise)
        if self.reject and self.class_feature_names_:
            labels = np.where(per_class.min(axis=1) > 1.0, -1, labels)
        with_edges = int(np.count_nonzero(np.bincount(np.searchsorted(graphs.node_ptr, graphs.edges[:, 0], side="right") - 1,
                                                      minlength=graphs.n_scenes))) if len(graphs.edges) else 0
        return Inference(labels.astype(np.int64), probabilities, per_class, unconverged, with_edges)

    def recalibrate(self, graphs: GraphFeatures, labels: NDArray[np.int64] | None = None, *,
                    groups: NDArray | None = None) -> CRFRecognizer:
        """Refit the temperature on labelled scenes of the data the model will meet (``labels`` default to
        ``graphs.labels``; unlabelled nodes are left out), and return the model; with ``cooccurrence='stated'``,
        the stated co-occurrence bias's strength first.

        A model trained on synthetic scenes fits its temperature on held-out synthetic scenes, where it is right
        far more often than on a real sensor's: its probabilities then over-state its confidence there. A few
        labelled real scenes (those ``kbrec refine`` fitted the ontology to) set it for the sensor instead. One
        number: it changes how confident the model is, never which class it prefers. ``selection_`` keeps the
        training's own record (its temperature included).

        With ``cooccurrence='stated'`` the affinities were most likely estimated from these very scenes (``kbrec
        refine`` on them), and scored on the edges they were counted from they would look better than they are.
        So the strength is chosen group by group: each group's scenes (``groups``, one key per scene, e.g. the
        room; each scene its own group by default) are scored with affinities estimated from the other groups'
        edges alone (``kbrec.features.pooled_affinity`` at chance with weight ``UNSTATED_WEIGHT``); the strength
        is the one under which these held-out predictions are right most often (``choose_strength``), and the
        temperature the one that calibrates them; the model then applies that strength to the affinities it was
        trained with (the ontology's, which may pool an engineer's statements and are written to 3 decimals). The
        pairwise features' weights, learned from the training scenes, are kept only where the held-out predictions
        are as good with them as without (dropped for good otherwise). That changes which class the model prefers,
        as context does.

        Parameters
        ----------
        graphs : GraphFeatures
            Labelled scene graphs, extracted as the model reads the data it will meet.
        labels : ndarray of int, shape (n_nodes,), optional
            Class indices; -1 leaves a node out.
        groups : array-like, shape (n_scenes,), optional
            Scenes that belong together (``cooccurrence='stated'``): held out together while the strength is chosen.

        Returns
        -------
        CRFRecognizer
            The model, its ``temperature_`` refitted.

        Raises
        ------
        ValueError
            ``labels`` of another length than the nodes, ``groups`` of another length than the scenes, or no
            labelled node.
        """
        self._check_fitted()
        check_graphs(self, graphs)
        y = np.asarray(graphs.labels if labels is None else labels, dtype=np.int64)
        if y.shape != (len(graphs.node_features),):
            raise ValueError(f"labels has shape {y.shape}, but the graphs have {len(graphs.node_features)} nodes")
        known = y >= 0
        if not known.any():
            raise ValueError("recalibrate needs labelled nodes; none of the graphs' nodes has a label")
        if groups is not None and len(groups) != graphs.n_scenes:
            raise ValueError(f"groups has {len(groups)} entries, but the graphs have {graphs.n_scenes} scenes")
        if self.cooccurrence == "stated":
            return self._recalibrate_stated(graphs, y, groups)
        return self._refit_temperature(graphs, y)

    def _refit_temperature(self, graphs: GraphFeatures, y: NDArray[np.int64]) -> CRFRecognizer:
        """The temperature under which the model's marginals best predict the labelled nodes."""
        unary, pairwise = self.potentials(graphs, np.float64 if self.inference == "exact" else np.float32)
        log_beliefs, per_class, _ = self._log_beliefs(graphs, unary, pairwise)
        softened = log_beliefs / self._distance_temperature(per_class.min(axis=1))[:, None]
        self.temperature_ = fit_temperature(softened[y >= 0], y[y >= 0])
        return self

    def _recalibrate_stated(self, graphs: GraphFeatures, y: NDArray[np.int64], groups: NDArray | None) -> CRFRecognizer:
        """``recalibrate`` with a stated co-occurrence bias: strength and temperature chosen group by group on
        affinities estimated without the group (see ``recalibrate``)."""
        k = len(self.classes_)
        keys = (np.arange(graphs.n_scenes) if groups is None
                else np.unique(np.asarray(groups).astype(str), return_inverse=True)[1])
        scene_of_node = np.repeat(np.arange(graphs.n_scenes), np.diff(graphs.node_ptr))
        edge_group = keys[scene_of_node[graphs.edges[:, 0]]] if len(graphs.edges) else np.zeros(0, np.int64)
        if len(np.unique(edge_group)) < 2:  # nothing to hold out from: the affinities would all be estimated from nothing
            self.selection_.strength_chosen_on += ("; not re-chosen on the labelled scenes: their edges lie in fewer "
                                                   "than two groups, so none can be held out")
            return self._refit_temperature(graphs, y)
        observed = neighbour_counts(graphs.edges, y, k)
        held_out = np.zeros((int(keys.max()) + 1 if len(keys) else 0, k, k))
        for g in np.unique(edge_group):
            rest = observed - neighbour_counts(graphs.edges[edge_group == g], y, k)
            held_out[g] = data_affinity(rest)
        dtype = np.float64 if self.inference == "exact" else np.float32
        unary = self.potentials(graphs, dtype)[0]
        no_bias = self._pairwise_table(*self._edge_design(graphs), self._with_bias(self._pairwise_x, 0.0), np.float64)
        per_edge = held_out[edge_group]
        softening = self._distance_temperature(self.class_atypicality(graphs).min(axis=1))[:, None]
        known = y >= 0

        def scores_with(features: float) -> Callable[[float], tuple[NDArray, NDArray]]:
            def scores(strength: float) -> tuple[NDArray, NDArray]:
                table = (features * no_bias + strength * per_edge).astype(dtype)
                labels = self._map(unary, table, graphs.edges, graphs.node_ptr)
                return labels[known], (self._log_marginals(graphs, unary, table)[0] / softening)[known]
            return scores

        # the pairwise features' weights were learned from the training scenes (synthetic rooms' geometry): kept
        # only where the labelled scenes, held out group by group, find them worth it (as strengths are chosen)
        choices = {kept: choose_strength(scores_with(float(kept)), y[known])
                   for kept in ((True, False) if self.pairwise_weights_.size and np.any(self.pairwise_weights_) else (False,))}

        def merit(kept: bool) -> tuple[float, float, bool]:
            s, _, accuracy, losses = choices[kept]
            return -round(accuracy[s], 12), round(losses[s], 12), not kept

        kept = min(choices, key=merit)
        strength, temperature, accuracy, losses = choices[kept]
        if not kept:
            self.pairwise_weights_ = np.zeros_like(self.pairwise_weights_)
        self.affinity_strength_ = strength
        self.pairwise_bias_ = self._stated_bias(strength)
        self.temperature_ = temperature
        self.selection_.strength, self.selection_.strength_accuracy = strength, accuracy
        self.selection_.strength_loss = losses
        dropped = "" if kept or len(choices) == 1 else (
            "; the pairwise features' weights from the training scenes dropped (held-out accuracy "
            f"{100 * max(choices[True][2].values()):.1f} % with them, {100 * accuracy[strength]:.1f} % without)")
        self.selection_.strength_chosen_on = (f"chosen on {int(known.sum())} labelled objects of "
                                              f"{len(np.unique(keys))} groups of scenes, each group held out{dropped}")
        return self

    def _log_beliefs(self, graphs: GraphFeatures, unary: NDArray, pairwise: NDArray) -> tuple[NDArray, NDArray, int]:
        """Log marginals before calibration, the per-class atypicality and the scenes BP did not converge on."""
        log_beliefs, unconverged = self._log_marginals(graphs, unary, pairwise)
        return log_beliefs, self.class_atypicality(graphs), unconverged

    def _log_marginals(self, graphs: GraphFeatures, unary: NDArray, pairwise: NDArray) -> tuple[NDArray, int]:
        """Log marginals before calibration (exact or by BP, as ``inference`` says), and the scenes BP did not
        converge on."""
        unconverged = 0
        if self.inference == "exact":
            log_beliefs = np.log(np.maximum(exact_marginals(unary, pairwise, graphs.edges, node_ptr=graphs.node_ptr), 1e-300))
        else:
            result = loopy_bp(unary, pairwise, graphs.edges, mode="sum", damping=self.bp_damping, tol=self.bp_tol,
                              max_iter=self.bp_max_iter, node_ptr=graphs.node_ptr, warn=False)
            log_beliefs = np.log(np.maximum(result.beliefs.astype(np.float64), 1e-300))
            unconverged = result.unconverged_scenes
        return log_beliefs, unconverged

    def _marginals(self, graphs: GraphFeatures, unary: NDArray, pairwise: NDArray) -> tuple[NDArray, NDArray, int]:
        """Calibrated marginals, the per-class atypicality and the scenes BP did not converge on."""
        log_beliefs, per_class, unconverged = self._log_beliefs(graphs, unary, pairwise)
        z = log_beliefs / (self.temperature_ * self._distance_temperature(per_class.min(axis=1)))[:, None]
        z -= z.max(axis=1, keepdims=True)
        probabilities = np.exp(z)
        probabilities /= probabilities.sum(axis=1, keepdims=True)
        return probabilities, per_class, unconverged

    def predict(self, graphs: GraphFeatures, *, inference: str | None = None) -> NDArray[np.int64]:
        """MAP class index per node (into ``classes_``; -1 for unknown when ``reject``), by ``inference``."""
        method = inference or self.inference
        if method not in ("bp", "icm", "exact"):
            raise ValueError(f"method not supported: {method!r}; use 'bp', 'icm' or 'exact'")
        unary, pairwise = self.potentials(graphs, np.float64 if method == "exact" else np.float32)
        labels = self._map(unary, pairwise, graphs.edges, graphs.node_ptr, method)
        if self.reject and self.class_feature_names_:
            labels = np.where(self.atypicality(graphs) > 1.0, -1, labels)
        return labels

    def predict_proba(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        """Per-node class probabilities, shape (n_nodes, n_classes): sum-product BP marginals (exact with 'exact'),
        calibrated by the fitted temperature."""
        unary, pairwise = self.potentials(graphs, np.float64 if self.inference == "exact" else np.float32)
        return self._marginals(graphs, unary, pairwise)[0]

    # ------------------------------------------------------------------ persistence (save and load: ModelFileEstimator)
    def _state(self, *, feature_set: str | None = None) -> tuple[dict[str, Any], dict[str, NDArray]]:
        """``save(path, *, domain=None, feature_set=None)``: ``feature_set`` records the feature set's notation."""
        meta = {"class_feature_names": list(self.class_feature_names_), "representation": self.representation_,
                "n_iter": self.n_iter_, "feature_set": feature_set, "selection": self.selection_.to_json(),
                "edges_read": "both ends"}
        arrays = {"unary_weights": self.unary_weights_, "class_weights": self.class_weights_,
                  "unary_bias": self.unary_bias_, "pairwise_weights": self.pairwise_weights_,
                  "pairwise_bias": self.pairwise_bias_,
                  "calibration": np.array([self.temperature_]), "atypicality_scale": self.atypicality_scale_,
                  "affinity": self.affinity_, "affinity_strength": np.array([self.affinity_strength_]),
                  **self.unary_scaler_.to_arrays("unary"), **self.pairwise_scaler_.to_arrays("pairwise")}
        return meta, arrays

    def _restore(self, meta: dict[str, Any], arrays: dict[str, NDArray]) -> None:
        if "representation" not in meta:
            raise ModelFileError("a CRF from an earlier kbrec (raw features, joint training); train it again with "
                                 "'kbrec train'")
        if meta.get("edges_read") != "both ends":  # before 2026-12-20 the same weights scored edges from one end
            raise ModelFileError("a CRF from an earlier kbrec, which read each edge from its first object only (its "
                                 "weights mean another model now); train it again with 'kbrec train'")
        self.class_feature_names_ = names(meta["class_feature_names"], "class_feature_names")
        self.representation_ = str(meta["representation"])
        self.n_iter_ = int(meta["n_iter"])
        self.unary_scaler_ = Standardizer.from_arrays(arrays, "unary")
        self.pairwise_scaler_ = Standardizer.from_arrays(arrays, "pairwise")
        k = len(self.classes_)
        w, v, b = (float_array(arrays, "unary_weights", 2), float_array(arrays, "class_weights", 2),
                   float_array(arrays, "unary_bias", 1))
        t, bb = float_array(arrays, "pairwise_weights", 3), float_array(arrays, "pairwise_bias", 2)
        calibration = np.asarray(arrays["calibration"], dtype=np.float64)
        scale = np.asarray(arrays["atypicality_scale"], dtype=np.float64)
        chosen = meta.get("selection") or {}
        self.selection_ = Selection(
            float(chosen.get("l2_unary", _PUBLISHED_L2)), chosen.get("l2_pairwise"), float(chosen.get("temperature", 1.0)),
            int(chosen.get("folds", 0)), {float(k): float(v) for k, v in chosen.get("unary_accuracy", {}).items()},
            {float(k): float(v) for k, v in chosen.get("context_accuracy", {}).items()},
            strength=None if chosen.get("strength") is None else float(chosen["strength"]),
            strength_accuracy={float(k): float(v) for k, v in chosen.get("strength_accuracy", {}).items()},
            strength_loss={float(k): float(v) for k, v in chosen.get("strength_loss", {}).items()},
            strength_chosen_on=str(chosen.get("strength_chosen_on", "")))
        if "affinity" in arrays:
            affinity = float_array(arrays, "affinity", 2)
            strength = np.asarray(arrays["affinity_strength"], dtype=np.float64)
        elif self.cooccurrence == "stated":
            raise ModelFileError("a CRF with cooccurrence='stated' but no affinities in the file; the file is corrupt: "
                                 "train it again")
        else:  # files before stated affinities: learned co-occurrence, nothing stated
            affinity, strength = np.zeros((k, k)), np.zeros(1)
        layout = self._layout()
        if (w.shape != (k, layout.fu) or v.shape != (k, layout.fc)
                or b.shape != (k,) or t.shape != (k, k, self.pairwise_scaler_.n_out) or bb.shape != (k, k)
                or calibration.shape != (1,) or not (np.isfinite(calibration[0]) and calibration[0] > 0)
                or scale.shape != (k, len(self.class_feature_names_) // 2) or np.isnan(scale).any()
                or affinity.shape != (k, k) or not np.isfinite(affinity).all()
                or strength.shape != (1,) or not (np.isfinite(strength[0]) and strength[0] >= 0)):
            raise ModelFileError("CRF arrays have inconsistent shapes or values; the file is corrupt: train it again")
        self.unary_weights_, self.class_weights_, self.unary_bias_ = w, v, b
        self.pairwise_weights_, self.pairwise_bias_ = t, bb
        self.temperature_, self.atypicality_scale_ = float(calibration[0]), scale
        self.affinity_, self.affinity_strength_ = affinity, float(strength[0])
