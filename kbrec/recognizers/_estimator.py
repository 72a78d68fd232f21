"""The base of kbrec's estimators that save themselves: the fitted check and model-file ``save``/``load``, once.

A subclass declares its file's kind and its fitted attributes, and supplies only its own metadata and arrays
through two hooks (``_state`` and ``_restore``); the base writes and reads what every model file holds (kind,
format and version, parameters, classes and, for a model trained for an ontology, the ontology and the features).
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
from sklearn.base import BaseEstimator

from kbrec._errors import NotFittedError
from kbrec.recognizers._validation import check_params
from kbrec.recognizers.model_file import check_domain, load_model_file, malformed_file, names, save_model_file

__all__ = ["ModelFileEstimator"]

# Fitted name tuples the base keeps in the file (as "classes", "unary_names", ...) when a subclass declares them.
_NAME_ATTRIBUTES = ("classes_", "unary_names_", "pairwise_names_")


class ModelFileEstimator(BaseEstimator):
    """A scikit-learn estimator with a fitted check and pickle-free model files (:mod:`kbrec.recognizers.model_file`).

    ``save`` writes the kind, the parameters (``get_params``; a seed is kept, a Generator is not), the
    ``classes_`` and, with ``domain`` for a model trained for an ontology, its IRI and version, the features used
    and the training source; the subclass's ``_state`` adds the rest. ``load`` reads them back, checks the
    parameters and the ontology, and hands the rest to the subclass's ``_restore``.

    Attributes a subclass sets
    --------------------------
    _kind : str
        The file's ``recognizer`` entry (``kbrec.load_model`` dispatches on it), e.g. ``'crf'``.
    _what : str
        What it is, for messages: ``'a CRF'``.
    _fitted : tuple of str
        The fitted attributes prediction uses (``fit`` and ``load`` set them); ``_check_fitted`` requires them all.
    _domain_check : {'features', 'classes'} or None, default=None
        How ``load(domain=...)`` checks the file against an ontology: its IRI, version, classes and ontology
        features ('features'), the same without the features ('classes', for inputs that are not ontology
        features), or not at all (None: the model is not trained for an ontology and takes no ``domain``).
    _fit_alternatives : tuple of str, default=()
        Other ways to get a fitted model, named in the NotFittedError (besides ``fit`` and ``load``).
    _constraints : dict, default={}
        Parameter constraints (:func:`kbrec.recognizers.check_params`), checked in ``fit`` and ``load``.

    Hooks
    -----
    _state(**options) -> (meta, arrays)
        The subclass's own JSON-able metadata and arrays; ``options`` are its extra ``save`` keywords.
    _restore(meta, arrays) -> None
        Set the fitted attributes from them, on a model built from the file's parameters. Raise ValueError (or
        another conversion error) for a malformed entry, ModelFileError for a well-formed but unusable file; the
        message names the file.
    """

    _kind: ClassVar[str]
    _what: ClassVar[str]
    _fitted: ClassVar[tuple[str, ...]]
    _domain_check: ClassVar[str | None] = None
    _fit_alternatives: ClassVar[tuple[str, ...]] = ()
    _constraints: ClassVar[dict[str, Any]] = {}

    def __sklearn_is_fitted__(self) -> bool:
        return all(hasattr(self, a) for a in self._fitted)

    def _check_fitted(self) -> None:
        """NotFittedError (also scikit-learn's) unless every declared fitted attribute is set."""
        if not self.__sklearn_is_fitted__():
            name = type(self).__name__
            ways = ", ".join(repr(w) for w in (*self._fit_alternatives, f"{name}.load"))
            raise NotFittedError(f"This {name} is not fitted yet; call 'fit' (or {ways}) first")

    def _state(self, **options: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        raise NotImplementedError

    def _restore(self, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        raise NotImplementedError

    def save(self, path: str | Path, *, domain: Any = None, **options: Any) -> Path:
        """Write the fitted model to ``path`` (``.npz`` arrays + JSON metadata, no pickle; ``.npz`` added when
        missing) and return the path written.

        Parameters
        ----------
        path : str or Path
        domain : DomainModel, default=None
            The ontology the model was trained for, recorded so that ``load(domain=...)`` can refuse another one
            (only for models trained for an ontology).
        **options
            The subclass's own keywords (``feature_set`` of the CRF and the local recogniser, ``segmentation`` of
            the point recogniser).

        Raises
        ------
        NotFittedError
            The model is not fitted.
        """
        self._check_fitted()
        if domain is not None and self._domain_check is None:
            raise TypeError(f"{type(self).__name__}.save() takes no 'domain': the model is not trained for an ontology")
        own, arrays = self._state(**options)
        meta: dict[str, Any] = {"recognizer": self._kind, "params": self._file_params()}
        meta.update({a[:-1]: list(getattr(self, a)) for a in _NAME_ATTRIBUTES if a in self._fitted})
        if self._domain_check is not None:
            meta.setdefault("pairwise_names", [])
            meta.update(training_source=getattr(self, "training_source_", None),
                        ontology_iri=getattr(domain, "ontology_iri", None), version_iri=getattr(domain, "version_iri", None))
        meta.update(own)
        return save_model_file(path, meta, arrays)

    def _file_params(self) -> dict[str, Any]:
        """``get_params()`` as a file keeps them: a seed is kept, a Generator (state, not a parameter) is not."""
        params = self.get_params(deep=False)
        if "random_state" in params:
            seed = params["random_state"]
            params["random_state"] = int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else None
        return params

    @classmethod
    def load(cls, path: str | Path, *, domain: Any = None) -> Self:
        """Read a model file written by ``save``.

        Parameters
        ----------
        path : str or Path
        domain : DomainModel, default=None
            Refuse a model trained for another ontology, class list or feature set than this one's.

        Raises
        ------
        ModelFileError
            Naming the file: it is missing, corrupt, of another kind or version, or does not match ``domain``.
        """
        meta, arrays = load_model_file(path, kind=cls._kind, what=cls._what)
        if domain is not None and cls._domain_check is None:
            raise TypeError(f"{cls.__name__}.load() takes no 'domain': the model is not trained for an ontology")
        with malformed_file(path, cls._kind):
            model = cls(**cls._params_from_file(meta["params"]))
            check_params(model)
            for a in _NAME_ATTRIBUTES:
                if a in cls._fitted:
                    setattr(model, a, names(meta[a[:-1]], a[:-1]))
            if isinstance(meta.get("training_source"), str):
                model.training_source_ = meta["training_source"]
            model._restore(meta, arrays)
        if domain is not None:
            check_domain(meta, domain, str(path), ontology_features=cls._domain_check == "features")
        return model

    @classmethod
    def _params_from_file(cls, saved: dict[str, Any]) -> dict[str, Any]:
        """The constructor's keywords from a file's parameters: those it takes (JSON lists back as tuples)."""
        known = inspect.signature(cls).parameters
        params = {k: tuple(v) if isinstance(v, list) else v for k, v in saved.items() if k in known}
        seed = params.get("random_state")
        if seed is not None and type(seed) is not int:
            raise ValueError(f"params.random_state must be an integer seed or null, got {seed!r}")
        return params
