"""The no-context baseline: multinomial logistic regression (scikit-learn) on each object's unary features."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator
from sklearn.linear_model import LogisticRegression

from kbrec._errors import ModelFileError, NotFittedError
from kbrec.features import GraphFeatures
from kbrec.recognizers.model_file import MALFORMED, check_domain, float_array, load_model_file, names, save_model_file
from kbrec.recognizers._preprocess import Standardizer
from kbrec.recognizers._validation import check_graphs, check_params

__all__ = ["LocalRecognizer"]


class LocalRecognizer(BaseEstimator):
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

    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise NotFittedError("This LocalRecognizer is not fitted yet; call 'fit' (or 'LocalRecognizer.load') first")

    def predict_proba(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        self._check_fitted()
        check_graphs(self, graphs)
        z = self.scaler_.transform(graphs.unary_columns()) @ self.coef_.T + self.intercept_
        z -= z.max(axis=1, keepdims=True)
        p = np.exp(z)
        return p / p.sum(axis=1, keepdims=True)

    def predict(self, graphs: GraphFeatures) -> NDArray[np.int64]:
        return np.argmax(self.predict_proba(graphs), axis=1)

    def save(self, path: str | Path, *, domain: Any = None, feature_set: str | None = None) -> Path:
        self._check_fitted()
        meta = {"recognizer": "local", "params": self.get_params(), "classes": list(self.classes_),
                "unary_names": list(self.unary_names_), "pairwise_names": [], "feature_set": feature_set,
                "class_feature_names": list(self.class_feature_names_), "representation": self.representation_,
                "training_source": getattr(self, "training_source_", None),
                "ontology_iri": getattr(domain, "ontology_iri", None), "version_iri": getattr(domain, "version_iri", None)}
        return save_model_file(path, meta, {"coef": self.coef_, "intercept": self.intercept_, **self.scaler_.to_arrays("unary")})

    @classmethod
    def load(cls, path: str | Path, *, domain: Any = None) -> LocalRecognizer:
        meta, arrays = load_model_file(path)
        if meta.get("recognizer") != "local":
            raise ModelFileError(f"{path}: holds a {meta.get('recognizer')!r} model, not a local one; load it with kbrec.load_model")
        if domain is not None:
            check_domain(meta, domain, str(path))
        try:
            model = cls(**meta["params"])
            check_params(model)
            model.classes_, model.unary_names_ = names(meta["classes"], "classes"), names(meta["unary_names"], "unary_names")
            model.class_feature_names_ = names(meta.get("class_feature_names", []), "class_feature_names")
            model.representation_ = str(meta.get("representation", "raw"))
            if isinstance(meta.get("training_source"), str):
                model.training_source_ = meta["training_source"]
            model.scaler_ = Standardizer.from_arrays(arrays, "unary")
            model.coef_, model.intercept_ = float_array(arrays, "coef", 2), float_array(arrays, "intercept", 1)
        except MALFORMED as exc:
            raise ModelFileError(f"{path}: corrupt or incomplete local model file ({type(exc).__name__}: {exc}); train it again") from None
        if model.coef_.shape != (len(model.classes_), model.scaler_.n_out) or model.intercept_.shape != (len(model.classes_),):
            raise ModelFileError(f"{path}: local model arrays have inconsistent shapes; the file is corrupt: train it again")
        model.n_iter_ = 0
        return model
