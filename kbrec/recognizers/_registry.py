"""The recogniser contract and its plugin registry (built-ins plus the ``kbrec.recognizers`` entry-point group)."""

from __future__ import annotations

from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from kbrec._errors import KbrecError, ModelFileError
from kbrec.features import GraphFeatures
from kbrec.recognizers._crf import CRFRecognizer
from kbrec.recognizers._local import LocalRecognizer
from kbrec.recognizers.model_file import load_model_file

__all__ = ["Recognizer", "ENTRY_POINT_GROUP", "available_recognizers", "get_recognizer", "load_model"]

ENTRY_POINT_GROUP = "kbrec.recognizers"
_BUILTIN: dict[str, type] = {"crf": CRFRecognizer, "local": LocalRecognizer}


@runtime_checkable
class Recognizer(Protocol):
    """What every recogniser offers: scikit-learn style ``fit``/``predict``/``predict_proba`` on GraphFeatures,
    parameters in ``__init__``, fitted state in attributes ending in ``_`` (``classes_`` among them), and pickle-free
    ``save``/``load``."""

    def fit(self, graphs: GraphFeatures, labels: NDArray[np.int64] | None = None) -> Recognizer: ...

    def predict(self, graphs: GraphFeatures) -> NDArray[np.int64]: ...

    def predict_proba(self, graphs: GraphFeatures) -> NDArray[np.float64]: ...

    def save(self, path: str | Path, **kwargs: Any) -> Path: ...


def _plugins() -> dict[str, Any]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available_recognizers() -> list[str]:
    """Names of the built-in recognisers and of those installed packages register."""
    return sorted(set(_BUILTIN) | set(_plugins()))


def get_recognizer(name_or_instance: str | Recognizer, **params: Any) -> Recognizer:
    """A recogniser by name (built-in or plugin, loaded lazily) with ``params``, or the instance given."""
    if not isinstance(name_or_instance, str):
        if params:
            raise ValueError("parameters go to the recogniser's constructor; pass a name, not an instance, with them")
        return name_or_instance
    if name_or_instance in _BUILTIN:
        return _BUILTIN[name_or_instance](**params)
    plugins = _plugins()
    if name_or_instance not in plugins:
        raise KbrecError(f"No recognizer {name_or_instance!r}; available: {', '.join(available_recognizers())}")
    cls = plugins[name_or_instance].load()
    return cls(**params)


def load_model(path: str | Path, *, domain: Any = None) -> Recognizer:
    """Load any model file, dispatching on the recogniser it names; ``domain`` checks it matches the ontology."""
    meta, _ = load_model_file(path)
    name = meta.get("recognizer")
    if not isinstance(name, str):
        raise ModelFileError(f"{path}: the model file names no recogniser (got {name!r}); it is corrupt: train it again")
    cls = _BUILTIN.get(name) or (_plugins()[name].load() if name in _plugins() else None)
    if cls is None:
        raise KbrecError(f"{path}: model of recognizer {name!r}, which is not installed; available: {', '.join(available_recognizers())}")
    return cls.load(path, domain=domain)
