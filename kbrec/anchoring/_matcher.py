"""The anchoring similarity: an SVM (scikit-learn, with Platt-scaled probabilities) on the distance, size difference and
confidence-vector difference of a detection and an anchor, trained on simulated observation pairs.

Prediction is re-implemented in NumPy from the fitted support vectors (checked against scikit-learn at fit time),
so the model file holds arrays only, never a pickle.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import StratifiedKFold, cross_val_predict
from sklearn.svm import SVC

from kbrec._errors import ModelFileError
from kbrec._random import RandomState, check_random_state
from kbrec.anchoring._observations import ObservationBank
from kbrec.recognizers import ModelFileEstimator

__all__ = ["AnchorMatcher", "pair_features", "simulated_pairs", "PAIR_FEATURES"]

PAIR_FEATURES = ("distance", "size_difference", "confidence_difference")


def pair_features(c1: NDArray, e1: NDArray, p1: NDArray | None, c2: NDArray, e2: NDArray, p2: NDArray | None) -> NDArray:
    """Rows of (centroid distance, norm of the sorted-extents difference, half the L1 distance of the confidence
    vectors) for paired arrays; a missing confidence (None or NaN row) gives 0.5, "don't know"."""
    d = np.linalg.norm(c1 - c2, axis=1)
    s = np.linalg.norm(-np.sort(-e1, axis=1) + np.sort(-e2, axis=1), axis=1)
    if p1 is None or p2 is None:
        q = np.full(len(d), 0.5)
    else:
        q = 0.5 * np.abs(p1 - p2).sum(axis=1)
        q = np.where(np.isfinite(q), q, 0.5)
    return np.stack([d, s, q], axis=1)


def simulated_pairs(centroid: NDArray, extents: NDArray, labels: NDArray[np.int64], scene_of: NDArray[np.int64],
                    bank: ObservationBank | None, *, gate: float = 0.3, position_noise: float = 0.015,
                    partial_view: float = 0.5, random_state: RandomState = None) -> tuple[NDArray, NDArray[np.int64]]:
    """Pair features and targets (1 = same object) from objects of synthetic scenes, each observed twice.

    An observation moves the centroid by ``position_noise`` plus up to half of a share of the object's extents (a
    partial view's box is off-centre) and shrinks its extents by up to that share, the share drawn up to
    ``partial_view`` per observation; its confidence vector comes from
    ``bank`` for the object's true class. Positives pair an object's two observations; negatives pair observations
    of different objects of the same scene closer than ``gate``.
    """
    rng = check_random_state(random_state)
    n = len(centroid)

    def observe() -> tuple[NDArray, NDArray, NDArray | None]:
        # How partial a view is varies from none to ``partial_view``, so that near-identical pairs are common too
        # (and the SVM's similarity falls off monotonically with distance).
        share = partial_view * rng.random((n, 1))
        shrink = 1.0 - share * rng.random((n, 3)) ** 2
        offset = (rng.random((n, 3)) - 0.5) * share * extents + rng.normal(0, position_noise, (n, 3))
        conf = bank.sample(labels, rng) if bank is not None else None
        return centroid + offset, extents * shrink, conf

    (c1, e1, p1), (c2, e2, p2) = observe(), observe()
    pos = pair_features(c1, e1, p1, c2, e2, p2)
    neg_i, neg_j = [], []
    for s in np.unique(scene_of):
        idx = np.flatnonzero(scene_of == s)
        if len(idx) < 2:
            continue
        a, b = np.triu_indices(len(idx), k=1)
        a, b = idx[a], idx[b]
        near = np.linalg.norm(centroid[a] - centroid[b], axis=1) < gate
        neg_i.append(a[near])
        neg_j.append(b[near])
    ni, nj = (np.concatenate(neg_i), np.concatenate(neg_j)) if neg_i else (np.zeros(0, int), np.zeros(0, int))
    neg = pair_features(c1[ni], e1[ni], None if p1 is None else p1[ni], c2[nj], e2[nj], None if p2 is None else p2[nj])
    x = np.concatenate([pos, neg])
    y = np.concatenate([np.ones(len(pos), np.int64), np.zeros(len(neg), np.int64)])
    return x, y


class AnchorMatcher(ModelFileEstimator):
    """Probability that a detection and an anchor are the same object.

    Parameters
    ----------
    kernel : {"linear", "rbf"}, default="linear"
        A linear kernel keeps the similarity falling monotonically with distance and size difference (an RBF
        kernel reached the same pair accuracy, 95 %, but rated identical boxes below slightly offset ones).
    C : float, default=1.0
        SVM regularisation.
    gamma : float or "scale", default="scale"
        RBF kernel width on standardised features.
    max_pairs : int, default=4000
        Training pairs kept (stratified subsample), which bounds the number of support vectors and so the cost
        of every frame.
    random_state : int, Generator or None

    Attributes
    ----------
    support_vectors_, dual_coef_ : ndarray
    intercept_, gamma_ : float
    platt_coef_, platt_intercept_ : float
        The sigmoid that turns decision values into probabilities.
    mean_, scale_ : ndarray of shape (3,)

    Model files: ``save(path)`` and ``AnchorMatcher.load(path)`` (:class:`~kbrec.recognizers.ModelFileEstimator`).
    """

    _kind, _what, _fit_alternatives = "anchor-matcher", "an anchor matcher", ("train_matcher",)
    _fitted = ("mean_", "scale_", "gamma_", "platt_coef_", "platt_intercept_", "support_vectors_", "dual_coef_",
               "intercept_")

    def __init__(self, *, kernel: str = "linear", C: float = 1.0, gamma: float | str = "scale",  # noqa: N803
                 max_pairs: int = 4000, random_state: RandomState = None) -> None:
        self.kernel = kernel
        self.C = C
        self.gamma = gamma
        self.max_pairs = max_pairs
        self.random_state = random_state

    def fit(self, x: NDArray, y: NDArray[np.int64]) -> AnchorMatcher:
        x, y = np.asarray(x, float), np.asarray(y, np.int64)
        if x.ndim != 2 or x.shape[1] != len(PAIR_FEATURES) or len(y) != len(x):
            raise ValueError(f"X must have shape (n, {len(PAIR_FEATURES)}) with one target per row; got {x.shape}, {y.shape}")
        if set(np.unique(y)) != {0, 1}:
            raise ValueError("the matcher needs both same-object (1) and different-object (0) pairs")
        if self.kernel not in ("linear", "rbf"):
            raise ValueError(f"The 'kernel' parameter of AnchorMatcher must be one of {{'linear', 'rbf'}}. Got {self.kernel!r}.")
        if not (isinstance(self.C, (int, float)) and self.C > 0):
            raise ValueError(f"The 'C' parameter of AnchorMatcher must be a number > 0. Got {self.C!r}.")
        rng = check_random_state(self.random_state)
        if len(y) > self.max_pairs:
            keep = np.concatenate([rng.choice(np.flatnonzero(y == c), min(int((y == c).sum()), self.max_pairs // 2),
                                              replace=False) for c in (0, 1)])
            x, y = x[keep], y[keep]
        self.mean_, self.scale_ = x.mean(axis=0), np.where(x.std(axis=0) > 1e-12, x.std(axis=0), 1.0)
        z = (x - self.mean_) / self.scale_
        self.gamma_ = float(1.0 / (z.shape[1] * z.var())) if self.gamma == "scale" else float(self.gamma)
        svm = SVC(C=self.C, kernel=self.kernel, gamma=self.gamma_)
        # Platt scaling: a sigmoid on decision values the SVM gives pairs it was not trained on (3-fold).
        folds = StratifiedKFold(3, shuffle=True, random_state=int(rng.integers(2**31)))
        held_out = cross_val_predict(svm, z, y, cv=folds, method="decision_function")
        platt = LogisticRegression(C=1e4).fit(held_out[:, None], y)
        self.platt_coef_, self.platt_intercept_ = float(platt.coef_[0, 0]), float(platt.intercept_[0])
        svm.fit(z, y)
        self.support_vectors_ = svm.support_vectors_.astype(float)
        self.dual_coef_ = svm.dual_coef_.ravel().astype(float)
        self.intercept_ = float(svm.intercept_[0])
        if not np.allclose(self.decision_function(x[:200]), svm.decision_function(z[:200]), atol=1e-8):  # pragma: no cover
            raise RuntimeError("the NumPy SVM decision function does not reproduce scikit-learn's; report your versions")
        self.n_support_ = len(self.dual_coef_)
        return self

    def decision_function(self, x: NDArray) -> NDArray:
        self._check_fitted()
        z = (np.asarray(x, float) - self.mean_) / self.scale_
        if self.kernel == "linear":
            return z @ (self.dual_coef_ @ self.support_vectors_) + self.intercept_
        d2 = (z * z).sum(1)[:, None] + (self.support_vectors_**2).sum(1)[None, :] - 2.0 * z @ self.support_vectors_.T
        return np.exp(-self.gamma_ * np.maximum(d2, 0.0)) @ self.dual_coef_ + self.intercept_

    def predict_proba(self, x: NDArray) -> NDArray:
        """Probability of "same object" for each row of pair features, shape (n,)."""
        f = self.decision_function(x)
        return 1.0 / (1.0 + np.exp(-np.clip(self.platt_coef_ * f + self.platt_intercept_, -500, 500)))

    # save(path) and load(path): ModelFileEstimator
    def _state(self) -> tuple[dict[str, Any], dict[str, NDArray]]:
        meta = {"features": list(PAIR_FEATURES), "intercept": self.intercept_, "gamma_value": self.gamma_,
                "platt": [self.platt_coef_, self.platt_intercept_]}
        return meta, {"support_vectors": self.support_vectors_, "dual_coef": self.dual_coef_, "mean": self.mean_,
                      "scale": self.scale_}

    def _restore(self, meta: dict[str, Any], arrays: dict[str, NDArray]) -> None:
        self.support_vectors_ = np.asarray(arrays["support_vectors"], float)
        self.dual_coef_ = np.asarray(arrays["dual_coef"], float)
        self.mean_, self.scale_ = np.asarray(arrays["mean"], float), np.asarray(arrays["scale"], float)
        self.intercept_, self.gamma_ = float(meta["intercept"]), float(meta["gamma_value"])
        self.platt_coef_, self.platt_intercept_ = (float(v) for v in meta["platt"])
        k = len(PAIR_FEATURES)
        if self.support_vectors_.ndim != 2 or self.support_vectors_.shape[1] != k or self.dual_coef_.ndim != 1 \
                or len(self.dual_coef_) != len(self.support_vectors_) or self.mean_.shape != (k,) or self.scale_.shape != (k,):
            raise ModelFileError("anchor-matcher arrays have inconsistent shapes; the file is corrupt: train it again")
        numbers = [self.support_vectors_, self.dual_coef_, self.mean_, self.scale_,
                   np.array([self.intercept_, self.gamma_, self.platt_coef_, self.platt_intercept_])]
        if not all(np.isfinite(a).all() for a in numbers) or (self.scale_ <= 0).any():
            raise ModelFileError("the anchor matcher holds NaN, infinite or non-positive scale values; the file is "
                                 "corrupt: train it again")
        self.n_support_ = len(self.dual_coef_)
