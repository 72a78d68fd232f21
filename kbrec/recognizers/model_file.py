"""Model files without pickle: one ``.npz`` with the arrays and a JSON metadata string (format, version, ontology,
classes, features, parameters), written atomically and read with ``allow_pickle=False``.

This is the public model-file layer every estimator that saves itself uses (through
:class:`kbrec.recognizers.ModelFileEstimator`: the CRF, the local recogniser, the point recogniser, the anchor
matcher; and the observation bank), and what a command reads to learn which ontology a model was trained for
(:func:`read_model_metadata`)."""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from kbrec._atomic import atomic_write
from kbrec._errors import ModelFileError

__all__ = ["MODEL_FORMAT", "MODEL_VERSION", "MALFORMED", "save_model_file", "load_model_file", "read_model_metadata",
           "check_domain", "float_array", "names", "malformed_file"]

MODEL_FORMAT, MODEL_VERSION = "kbrec-model", 1


def save_model_file(path: str | Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Path:
    """Write ``arrays`` and ``meta`` (JSON-able) atomically to ``path`` (``.npz`` added when missing)."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    header = {"format": MODEL_FORMAT, "version": MODEL_VERSION, **meta}
    with atomic_write(path, "wb") as fh:
        np.savez(fh, __metadata__=np.array(json.dumps(header)), **arrays)
    return path


# What converting a corrupt file's content raises: loaders turn these into a ModelFileError naming the file.
MALFORMED = (KeyError, IndexError, TypeError, ValueError, AttributeError, OverflowError)


def read_model_metadata(path: str | Path) -> dict[str, Any]:
    """A model file's metadata: the recogniser, its ontology's IRI and version, its classes and parameters."""
    return load_model_file(path)[0]


def load_model_file(path: str | Path, *, kind: str | None = None,
                    what: str | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(metadata, arrays) of a model file; a ModelFileError naming the file for anything that is not one, or (with
    ``kind``) for a file of another kind than ``kind`` (its ``recognizer`` entry; ``what`` says what that is)."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a single .npy array
            raise ValueError("a single NumPy array, not an .npz archive")
        with data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(str(arrays.pop("__metadata__")))
    # zipfile raises NotImplementedError for an unknown compression method and zlib.error for a damaged deflate stream
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError, NotImplementedError, zlib.error, RecursionError) as exc:
        raise ModelFileError(f"{path}: not a readable kbrec model file ({type(exc).__name__}: {exc}); it may be truncated "
                             "or corrupt: train it again with 'kbrec train'") from None
    if not isinstance(meta, dict):
        raise ModelFileError(f"{path}: not a kbrec model file (its metadata is a JSON {type(meta).__name__}, not an object)")
    if meta.get("format") != MODEL_FORMAT:
        raise ModelFileError(f"{path}: not a kbrec model file (format {meta.get('format')!r})")
    if meta.get("version") != MODEL_VERSION:
        raise ModelFileError(f"{path}: model file version {meta.get('version')!r}; this kbrec reads version {MODEL_VERSION}: "
                             "train the model again with this kbrec ('kbrec train')")
    found = meta.get("recognizer")
    if kind is not None and found != kind:
        from kbrec.recognizers._registry import available_recognizers  # the registry builds on this module

        hint = "; load it with kbrec.load_model" if isinstance(found, str) and found in available_recognizers() else ""
        raise ModelFileError(f"{path}: holds a {found!r} model, not {what or repr(kind) + ' model'}{hint}")
    return meta, arrays


@contextmanager
def malformed_file(path: str | Path, kind: str, *, remedy: str = "train it again") -> Iterator[None]:
    """Turn what converting a file's content raises (MALFORMED) into a ModelFileError naming the file and its
    ``kind``; a ModelFileError raised inside (a well-formed but unusable file) gets the file's name in front."""
    try:
        yield
    except ModelFileError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
    except MALFORMED as exc:
        raise ModelFileError(f"{path}: corrupt or incomplete {kind!r} model file ({type(exc).__name__}: {exc}); "
                             f"{remedy}") from None


def float_array(arrays: dict[str, np.ndarray], name: str, ndim: int) -> np.ndarray:
    """``arrays[name]`` as a finite float array of ``ndim`` dimensions; ValueError (one of MALFORMED) otherwise."""
    a = np.asarray(arrays[name], dtype=np.float64)
    if a.ndim != ndim:
        raise ValueError(f"array {name!r} has {a.ndim} dimension(s), not {ndim}")
    if not np.isfinite(a).all():
        raise ValueError(f"array {name!r} holds NaN or infinite values")
    return a


def names(value: Any, what: str) -> tuple[str, ...]:
    """A metadata list of names as a tuple of str; TypeError (one of MALFORMED) for anything else."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise TypeError(f"{what} must be a list of names, got {value!r}")
    return tuple(value)


def check_domain(meta: dict[str, Any], domain: Any, path: str, *, ontology_features: bool = True) -> None:
    """Raise ModelFileError when a model was trained for another ontology, classes or feature set than ``domain``'s
    (``ontology_features=False`` for models whose inputs are not ontology features, such as point descriptors)."""
    problems = []
    if meta.get("ontology_iri") != domain.ontology_iri:
        problems.append(f"trained for ontology {meta.get('ontology_iri')}, not {domain.ontology_iri}")
    elif meta.get("version_iri") != domain.version_iri:
        problems.append(f"trained for ontology version {meta.get('version_iri')}, the ontology is now {domain.version_iri}")
    if tuple(meta.get("classes", ())) != domain.class_names:
        problems.append(f"classes {meta.get('classes')} differ from the ontology's {list(domain.class_names)}")
    names = {f.name for f in domain.features}
    used = meta.get("unary_names", []) + meta.get("pairwise_names", []) if ontology_features else []
    missing = [n for n in used if n not in names]
    if missing:
        problems.append(f"features {missing} are no longer in the ontology")
    if problems:
        raise ModelFileError(f"{path}: the model does not match the current ontology: " + "; ".join(problems)
                             + ". Retrain it with 'kbrec train'")
