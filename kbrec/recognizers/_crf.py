"""The CRF recogniser: a log-linear conditional random field over scene graphs.

Sign convention: the model learns log-potentials (scores). The unary score of node i in class l is
``phi_i(l) = w_l . f(x_i) + b_l`` and the pairwise score of edge (i, j) in classes (l, m) is
``psi_ij(l, m) = theta_lm . g(x_i, x_j) + B_lm`` (B is the co-occurrence bias). The energy is minus their sum and
``P(y | x) = exp(sum phi + sum psi) / Z``, so MAP maximises the scores.

With local-recogniser confidences ``c_i``, ``confidence="multiply"`` is the published Eq. 6:
``phi_i(l) = (w_l . f(x_i) + b_l) * c_i(l)``; ``confidence="log"`` adds ``log c_i(l)`` as a weight-free term.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.special import logsumexp

from kbrec._errors import ConvergenceWarning, ModelFileError, NotFittedError
from kbrec._random import RandomState
from kbrec.features import GraphFeatures
from kbrec.recognizers._inference import exact_map, exact_marginals, icm, loopy_bp
from kbrec.recognizers._model_io import MALFORMED, check_domain, float_array, load_model_file, names, save_model_file
from kbrec.recognizers._preprocess import Standardizer
from kbrec.recognizers._validation import check_graphs, check_params

__all__ = ["CRFRecognizer"]

_EPS = 1e-6
_Z_LIMIT = 1e6  # standard deviations; see CRFRecognizer._design


class CRFRecognizer:
    """Conditional random field trained by maximum pseudo-likelihood (scipy's L-BFGS-B, analytic gradients).

    Parameters
    ----------
    inference : {'bp', 'icm', 'exact'}, default='bp'
        MAP inference for ``predict``: max-product loopy BP, ICM (the published method), or exact variable
        elimination (small graphs). ``predict_proba`` uses sum-product BP, or exact marginals with 'exact'.
    tying : {'full', 'symmetric', 'diagonal'}, default='full'
        Pairwise weights per ordered class pair, shared by (l, m) and (m, l), or only for equal classes.
    confidence : {'multiply', 'log', 'ignore'}, default='multiply'
        How local-recogniser confidences enter the unary factor (see the module docstring).
    l2_unary, l2_pairwise : float, default=1e-3
        L2 strengths on unary weights and on pairwise weights and biases (the loss is the mean over nodes).
    max_iter : int, default=300
        L-BFGS-B iterations.
    icm_restarts : int, default=0
        Random restarts of ICM after the first run from the unary argmax; each scene keeps its best labelling.
        The published method runs ICM once (0).
    bp_damping : float, default=0.25
        Weight of the old message in each update (0.2-0.3 converge fastest on synthetic scenes at the same
        accuracy; 0 oscillates more).
    bp_tol : float, default=1e-3
        A scene stops when no log-message changes by more than this.
    bp_max_iter : int, default=100
    random_state : int, Generator or None, default=None

    Attributes
    ----------
    classes_ : tuple of str
    unary_names_, pairwise_names_ : tuple of str
    unary_weights_ : ndarray of shape (n_classes, n_unary_columns)
    unary_bias_ : ndarray of shape (n_classes,)
    pairwise_weights_ : ndarray of shape (n_classes, n_classes, n_pairwise_columns)
    pairwise_bias_ : ndarray of shape (n_classes, n_classes)
    n_iter_ : int
    """

    _parameter_constraints = {
        "inference": {"bp", "icm", "exact"},
        "tying": {"full", "symmetric", "diagonal"},
        "confidence": {"multiply", "log", "ignore"},
        "l2_unary": (0.0, None), "l2_pairwise": (0.0, None), "max_iter": (1, None), "icm_restarts": (0, None),
        "bp_damping": (0.0, 0.999), "bp_tol": (0.0, None), "bp_max_iter": (1, None),
    }

    def __init__(self, inference: str = "bp", *, tying: str = "full", confidence: str = "multiply", l2_unary: float = 1e-3,
                 l2_pairwise: float = 1e-3, max_iter: int = 300, icm_restarts: int = 0, bp_damping: float = 0.25,
                 bp_tol: float = 1e-3, bp_max_iter: int = 100, random_state: RandomState = None) -> None:
        self.inference = inference
        self.tying = tying
        self.confidence = confidence
        self.l2_unary = l2_unary
        self.l2_pairwise = l2_pairwise
        self.max_iter = max_iter
        self.icm_restarts = icm_restarts
        self.bp_damping = bp_damping
        self.bp_tol = bp_tol
        self.bp_max_iter = bp_max_iter
        self.random_state = random_state

    def get_params(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("inference", "tying", "confidence", "l2_unary", "l2_pairwise", "max_iter",
                                              "icm_restarts", "bp_damping", "bp_tol", "bp_max_iter")}

    # ------------------------------------------------------------------ potentials
    def _tie(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.tying == "symmetric":
            return 0.5 * (theta + np.swapaxes(theta, 0, 1))
        if self.tying == "diagonal":
            k = theta.shape[0]
            mask = np.eye(k).reshape((k, k) + (1,) * (theta.ndim - 2))
            return theta * mask
        return theta

    def _design(self, graphs: GraphFeatures) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
        """Standardised unary and pairwise features, and the confidence term (None when no object has one).

        Features are clipped to +-``_Z_LIMIT`` standard deviations: further out they tell the CRF nothing more, and
        they would overflow the float32 potentials of approximate inference (NaN messages).
        """
        xu = np.clip(self.unary_scaler_.transform(graphs.node_features), -_Z_LIMIT, _Z_LIMIT)
        xp = np.clip(self.pairwise_scaler_.transform(graphs.edge_features), -_Z_LIMIT, _Z_LIMIT)
        if graphs.confidence is None or self.confidence == "ignore":
            return xu, xp, None
        k = len(self.classes_)
        conf = np.ones((len(xu), k))
        has = np.all(np.isfinite(graphs.confidence), axis=1)
        c = np.clip(graphs.confidence[has], 0.0, None)
        total = c.sum(axis=1, keepdims=True)
        conf[has] = np.where(total > 0, c / np.where(total > 0, total, 1.0), 1.0 / k)
        if self.confidence == "log":
            log_conf = np.zeros((len(xu), k))
            log_conf[has] = np.log(conf[has] + _EPS)
            return xu, xp, log_conf
        return xu, xp, conf

    def _unary_scores(self, xu: NDArray, conf: NDArray | None, w: NDArray, b: NDArray) -> NDArray:
        base = xu @ w.T + b
        if conf is None:
            return base
        return base + conf if self.confidence == "log" else base * conf

    def potentials(self, graphs: GraphFeatures, dtype: type = np.float64) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
        """Unary (n_nodes, n_classes) and pairwise (n_edges, n_classes, n_classes) log-potentials of a batch.

        Approximate inference uses ``float32`` tables: they halve the memory traffic that dominates it, and seven
        significant digits are far more than MAP labels and marginals need.
        """
        self._check_fitted()
        check_graphs(self, graphs)
        xu, xp, conf = self._design(graphs)
        unary = self._unary_scores(xu, conf, self.unary_weights_, self.unary_bias_).astype(dtype, copy=False)
        k = len(self.classes_)
        flat = self.pairwise_weights_.reshape(k * k, -1).astype(dtype)
        pairwise = xp.astype(dtype, copy=False) @ flat.T
        pairwise += self.pairwise_bias_.reshape(-1).astype(dtype)  # in place: a second (n_edges, k*k) array costs more than the product
        return unary, pairwise.reshape(-1, k, k)

    # ------------------------------------------------------------------ training
    def _pseudo_likelihood(self, graphs: GraphFeatures, y: NDArray[np.int64]) -> tuple[Any, Any, list[int]]:
        """(objective(x) -> (loss, gradient), unpack(x) -> weights, sizes) of the penalised negative pseudo-log-
        likelihood on standardised features (the scalers must be fitted)."""
        k = len(self.classes_)
        xu, xp, conf = self._design(graphs)
        fu, fp, n, e = xu.shape[1], xp.shape[1], len(y), len(graphs.edges)
        ei, ej = graphs.edges[:, 0], graphs.edges[:, 1]
        src = sp.csr_matrix((np.ones(e), (ei, np.arange(e))), shape=(n, e))
        dst = sp.csr_matrix((np.ones(e), (ej, np.arange(e))), shape=(n, e))
        by_dst_label = [np.flatnonzero(y[ej] == m) for m in range(k)]
        by_src_label = [np.flatnonzero(y[ei] == m) for m in range(k)]
        onehot = np.eye(k)[y]
        sizes = [k * fu, k, k * k * fp, k * k]
        cuts = np.cumsum(sizes)[:-1]

        def unpack(x: NDArray) -> tuple[NDArray, ...]:
            w, b, t, bb = np.split(x, cuts)
            return w.reshape(k, fu), b, t.reshape(k, k, fp), bb.reshape(k, k)

        def objective(x: NDArray) -> tuple[float, NDArray]:
            w, b, t_free, bb_free = unpack(x)
            t, bb = self._tie(t_free), self._tie(bb_free)
            cond = self._unary_scores(xu, conf, w, b)
            # psi_e(l, y_j) for node i's conditional and psi_e(y_i, l) for node j's, grouped by the fixed label
            a_src = np.zeros((e, k))
            a_dst = np.zeros((e, k))
            for m in range(k):
                sel = by_dst_label[m]
                if len(sel):
                    a_src[sel] = xp[sel] @ t[:, m, :].T + bb[:, m]
                sel = by_src_label[m]
                if len(sel):
                    a_dst[sel] = xp[sel] @ t[m, :, :].T + bb[m, :]
            if e:
                cond = cond + src @ a_src + dst @ a_dst
            log_z = logsumexp(cond, axis=1)
            loss = float(np.sum(log_z - cond[np.arange(n), y])) / n
            r = (np.exp(cond - log_z[:, None]) - onehot) / n
            r_unary = r if conf is None or self.confidence == "log" else r * conf
            gw = r_unary.T @ xu + self.l2_unary * w
            gb = r_unary.sum(axis=0)
            gt = np.zeros((k, k, fp))
            gbb = np.zeros((k, k))
            if e:
                ri, rj = r[ei], r[ej]
                for m in range(k):
                    sel = by_dst_label[m]
                    if len(sel):
                        gt[:, m, :] += ri[sel].T @ xp[sel]
                        gbb[:, m] += ri[sel].sum(axis=0)
                    sel = by_src_label[m]
                    if len(sel):
                        gt[m, :, :] += rj[sel].T @ xp[sel]
                        gbb[m, :] += rj[sel].sum(axis=0)
            gt = self._tie(gt) + self.l2_pairwise * t_free
            gbb = self._tie(gbb) + self.l2_pairwise * bb_free
            loss += 0.5 * self.l2_unary * float(np.sum(w * w)) + 0.5 * self.l2_pairwise * float(np.sum(t_free * t_free) + np.sum(bb_free * bb_free))
            return loss, np.concatenate([gw.ravel(), gb, gt.ravel(), gbb.ravel()])

        return objective, unpack, sizes

    def fit(self, graphs: GraphFeatures, labels: NDArray[np.int64] | None = None) -> CRFRecognizer:
        """Fit on labelled scene graphs (``labels`` default to ``graphs.labels``; every node must be labelled)."""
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
        self.classes_ = tuple(graphs.class_names)
        self.unary_names_ = tuple(graphs.unary_names)
        self.pairwise_names_ = tuple(graphs.pairwise_names)
        self.unary_scaler_ = Standardizer.fit(graphs.node_features)
        self.pairwise_scaler_ = Standardizer.fit(graphs.edge_features)
        objective, unpack, sizes = self._pseudo_likelihood(graphs, y)
        x0 = np.zeros(int(np.sum(sizes)))
        res = minimize(objective, x0, jac=True, method="L-BFGS-B", options={"maxiter": self.max_iter})
        if res.status != 0:
            warnings.warn(ConvergenceWarning(f"L-BFGS-B did not converge: {res.message}; raise max_iter or the L2 strengths"),
                          stacklevel=2)
        w, b, t, bb = unpack(res.x)
        self.unary_weights_, self.unary_bias_ = w, b
        self.pairwise_weights_, self.pairwise_bias_ = self._tie(t), self._tie(bb)
        self.n_iter_ = int(res.nit)
        self.training_loss_ = float(res.fun)
        return self

    # ------------------------------------------------------------------ prediction
    def _check_fitted(self) -> None:
        if not hasattr(self, "unary_weights_"):
            raise NotFittedError("This CRFRecognizer is not fitted yet; call 'fit' (or 'CRFRecognizer.load') first")

    def predict(self, graphs: GraphFeatures, *, inference: str | None = None) -> NDArray[np.int64]:
        """MAP class index per node (into ``classes_``), by ``inference`` (default: the estimator's)."""
        method = inference or self.inference
        if method not in ("bp", "icm", "exact"):
            raise ValueError(f"method not supported: {method!r}; use 'bp', 'icm' or 'exact'")
        if method == "exact":
            unary, pairwise = self.potentials(graphs)
            return exact_map(unary, pairwise, graphs.edges, node_ptr=graphs.node_ptr)
        unary, pairwise = self.potentials(graphs, np.float32)
        if method == "icm":
            labels, _ = icm(unary, pairwise, graphs.edges, node_ptr=graphs.node_ptr, restarts=self.icm_restarts,
                            random_state=self.random_state)
            return labels
        return loopy_bp(unary, pairwise, graphs.edges, mode="max", damping=self.bp_damping, tol=self.bp_tol,
                        max_iter=self.bp_max_iter, node_ptr=graphs.node_ptr).labels

    def predict_proba(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        """Per-node class probabilities, shape (n_nodes, n_classes): sum-product BP marginals (exact with 'exact')."""
        if self.inference == "exact":
            unary, pairwise = self.potentials(graphs)
            return exact_marginals(unary, pairwise, graphs.edges, node_ptr=graphs.node_ptr)
        unary, pairwise = self.potentials(graphs, np.float32)
        return loopy_bp(unary, pairwise, graphs.edges, mode="sum", damping=self.bp_damping, tol=self.bp_tol,
                        max_iter=self.bp_max_iter, node_ptr=graphs.node_ptr).beliefs

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path, *, domain: Any = None, feature_set: str | None = None) -> Path:
        """Write the model (``.npz`` + JSON metadata, no pickle); ``domain`` records the ontology it was trained for."""
        self._check_fitted()
        meta = {"recognizer": "crf", "params": {**self.get_params()}, "classes": list(self.classes_),
                "unary_names": list(self.unary_names_), "pairwise_names": list(self.pairwise_names_),
                "n_iter": self.n_iter_, "feature_set": feature_set,
                "ontology_iri": getattr(domain, "ontology_iri", None), "version_iri": getattr(domain, "version_iri", None)}
        arrays = {"unary_weights": self.unary_weights_, "unary_bias": self.unary_bias_,
                  "pairwise_weights": self.pairwise_weights_, "pairwise_bias": self.pairwise_bias_,
                  **self.unary_scaler_.to_arrays("unary"), **self.pairwise_scaler_.to_arrays("pairwise")}
        return save_model_file(path, meta, arrays)

    @classmethod
    def load(cls, path: str | Path, *, domain: Any = None) -> CRFRecognizer:
        """Read a model file; with ``domain``, refuse one trained for another ontology, class list or feature set."""
        meta, arrays = load_model_file(path)
        if meta.get("recognizer") != "crf":
            raise ModelFileError(f"{path}: holds a {meta.get('recognizer')!r} model, not a CRF; load it with kbrec.load_model")
        if domain is not None:
            check_domain(meta, domain, str(path))
        try:
            model = cls(**{k: v for k, v in meta["params"].items() if k in cls._parameter_constraints})
            check_params(model)
            model.classes_ = names(meta["classes"], "classes")
            model.unary_names_ = names(meta["unary_names"], "unary_names")
            model.pairwise_names_ = names(meta["pairwise_names"], "pairwise_names")
            model.n_iter_ = int(meta["n_iter"])
            model.unary_scaler_ = Standardizer.from_arrays(arrays, "unary")
            model.pairwise_scaler_ = Standardizer.from_arrays(arrays, "pairwise")
            k = len(model.classes_)
            w, b = float_array(arrays, "unary_weights", 2), float_array(arrays, "unary_bias", 1)
            t, bb = float_array(arrays, "pairwise_weights", 3), float_array(arrays, "pairwise_bias", 2)
        except MALFORMED as exc:
            raise ModelFileError(f"{path}: corrupt or incomplete CRF model file ({type(exc).__name__}: {exc}); train it again") from None
        if w.shape != (k, model.unary_scaler_.n_out) or b.shape != (k,) or t.shape != (k, k, model.pairwise_scaler_.n_out) or bb.shape != (k, k):
            raise ModelFileError(f"{path}: CRF arrays have inconsistent shapes; the file is corrupt: train it again")
        model.unary_weights_, model.unary_bias_, model.pairwise_weights_, model.pairwise_bias_ = w, b, t, bb
        return model
