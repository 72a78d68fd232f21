"""The no-context baseline: multinomial logistic regression (scikit-learn) on each object's unary features."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.linear_model import LogisticRegression

from kbrec._errors import ModelFileError
from kbrec.features import GraphFeatures
from kbrec.recognizers._estimator import ModelFileEstimator
from kbrec.recognizers.model_file import float_array, names
from kbrec.recognizers._preprocess import Standardizer
from kbrec.recognizers._validation import check_graphs, check_params

__all__ = ["LocalRecognizer"]


class LocalRecognizer(ModelFileEstimator):
    """Classifies every object on its own from its unary features (no context): the baseline the CRF must beat.

    Parameters
    ----------
    C : float, default=1.0
        Inverse L2 strength of the logistic regression.
    max_iter : int, default=500

    Attributes
    ----------
    classes_, unary_names_ : tuple of str
    coef_ : ndarray of shape (n_classes, n_columns)
    intercept_ : ndarray of shape (n_classes,)
    """

    _constraints = {"C": (0.0, None), "max_iter": (1, None)}
    _kind, _what, _domain_check = "local", "a local one", "features"
    _fitted = ("classes_", "unary_names_", "class_feature_names_", "representation_", "scaler_", "coef_", "intercept_")

    def __init__(self, *, C: float = 1.0, max_iter: int = 500) -> None:  # noqa: N803 - scikit-learn's name
        self.C = C
        self.max_iter = max_iter

    def fit(self, graphs: GraphFeatures, labels: NDArray[np.int64] | None = None) -> LocalRecognizer:
        check_params(self)
        y = np.asarray(graphs.labels if labels is None else labels, dtype=np.int64)
        keep = y >= 0
        self.classes_ = tuple(graphs.class_names)
        self.unary_names_ = tuple(graphs.unary_names)
        self.class_feature_names_ = tuple(graphs.class_feature_names) if graphs.class_features is not None else ()
        self.representation_ = graphs.representation
        columns = graphs.unary_columns()
        self.scaler_ = Standardizer.fit(columns[keep])
        x = self.scaler_.transform(columns[keep])
        model = LogisticRegression(C=self.C, max_iter=self.max_iter).fit(x, y[keep])
        k = len(self.classes_)
        self.coef_ = np.zeros((k, x.shape[1]))
        self.intercept_ = np.full(k, -1e3)  # classes absent from training are never predicted
        self.coef_[model.classes_] = model.coef_ if len(model.classes_) > 2 else np.vstack([-model.coef_, model.coef_]) / 2
        self.intercept_[model.classes_] = model.intercept_ if len(model.classes_) > 2 else np.array([-1, 1]) * model.intercept_ / 2
        self.n_iter_ = int(np.max(model.n_iter_))
        return self

    def predict_proba(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        self._check_fitted()
        check_graphs(self, graphs)
        z = self.scaler_.transform(graphs.unary_columns()) @ self.coef_.T + self.intercept_
        z -= z.max(axis=1, keepdims=True)
        p = np.exp(z)
        return p / p.sum(axis=1, keepdims=True)

    def predict(self, graphs: GraphFeatures) -> NDArray[np.int64]:
        return np.argmax(self.predict_proba(graphs), axis=1)

    # save(path, *, domain=None, feature_set=None) and load(path, *, domain=None): ModelFileEstimator
    def _state(self, *, feature_set: str | None = None) -> tuple[dict[str, Any], dict[str, NDArray]]:
        meta = {"feature_set": feature_set, "class_feature_names": list(self.class_feature_names_),
                "representation": self.representation_}
        return meta, {"coef": self.coef_, "intercept": self.intercept_, **self.scaler_.to_arrays("unary")}

    def _restore(self, meta: dict[str, Any], arrays: dict[str, NDArray]) -> None:
        self.class_feature_names_ = names(meta.get("class_feature_names", []), "class_feature_names")
        self.representation_ = str(meta.get("representation", "raw"))
        self.scaler_ = Standardizer.from_arrays(arrays, "unary")
        self.coef_, self.intercept_ = float_array(arrays, "coef", 2), float_array(arrays, "intercept", 1)
        if self.coef_.shape != (len(self.classes_), self.scaler_.n_out) or self.intercept_.shape != (len(self.classes_),):
            raise ModelFileError("local model arrays have inconsistent shapes; the file is corrupt: train it again")
        self.n_iter_ = 0
