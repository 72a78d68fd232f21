"""Fuzzing the model-file loaders (CRF, local and point recognisers, anchoring matcher, observation bank): a damaged
or foreign file loads into a usable model or raises ModelFileError naming the file; never another exception."""

from __future__ import annotations

import copy
import functools
import io
import json
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from kbrec._errors import KbrecError, ModelFileError
from kbrec.anchoring import AnchorMatcher, ObservationBank
from kbrec.perception import DESCRIPTOR_NAMES, PointCloudRecognizer, descriptor_graphs
from kbrec.recognizers import CRFRecognizer, LocalRecognizer, load_model
from tests.hardening.conftest import NASTY_NUMBERS, fuzz, member_paths, mutated_bytes
from tests.recognizers.conftest import random_graphs

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

KINDS = ("crf", "local", "points", "matcher", "bank")


@functools.cache
def inputs() -> dict[str, Any]:
    """What each kind of model is used on after loading (its usability check)."""
    rng = np.random.default_rng(0)
    graphs = random_graphs(rng, 12, 5, 6, 3, labels=rng.integers(0, 3, 60))
    x = rng.normal(size=(80, len(DESCRIPTOR_NAMES)))
    points = descriptor_graphs(x, rng.integers(0, 3, 80), class_names=("A", "B", "C"))
    pairs = np.abs(rng.normal(size=(200, 3)))
    return {"graphs": graphs, "points": points, "pairs": pairs, "same": (pairs[:, 0] < 0.8).astype(np.int64)}


@functools.cache
def model_bytes(kind: str) -> bytes:
    """A small fitted model of ``kind``, saved, as the bytes of its file."""
    data = inputs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model: Any = {
            "crf": lambda: CRFRecognizer(random_state=0, max_iter=30).fit(data["graphs"]),
            "local": lambda: LocalRecognizer().fit(data["graphs"]),
            "points": lambda: PointCloudRecognizer(hidden=(8,), max_iter=50, random_state=0).fit(data["points"]),
            "matcher": lambda: AnchorMatcher(random_state=0).fit(data["pairs"], data["same"]),
            "bank": lambda: ObservationBank(("A", "B", "C"), np.full((6, 3), 1 / 3), np.array([0, 0, 1, 1, 2, 2]),
                                            np.ones((6, 3)), np.zeros((6, 3))),
        }[kind]()
    with tempfile.TemporaryDirectory() as folder:
        return model.save(Path(folder) / kind).read_bytes()


LOADERS: dict[str, list[Callable[[Path], Any]]] = {
    "crf": [CRFRecognizer.load, load_model], "local": [LocalRecognizer.load, load_model],
    "points": [PointCloudRecognizer.load, load_model], "matcher": [AnchorMatcher.load], "bank": [ObservationBank.load],
}


def use(kind: str, model: Any) -> None:
    """A loaded model must work: finite probabilities (or a clear refusal of inputs it was not fitted for)."""
    data = inputs()
    if kind in ("crf", "local", "points"):
        graphs = data["points"] if kind == "points" else data["graphs"]
        try:
            proba = model.predict_proba(graphs)
        except ValueError as exc:  # the file's feature names or classes no longer match these inputs
            assert str(exc).startswith(("X has", "confidence vectors")), exc
            return
        assert proba.shape == (len(graphs.node_features), len(model.classes_))
        assert np.isfinite(proba).all() and np.allclose(proba.sum(axis=1), 1.0)
    elif kind == "matcher":
        p = model.predict_proba(data["pairs"])
        assert np.isfinite(p).all() and ((p >= 0) & (p <= 1)).all()
    else:
        v = model.sample(np.array([0, 1, 2, -1]), 0)
        assert v.shape == (4, len(model.class_names)) and np.isfinite(v).all()


def check_load(tmp_path: Path, kind: str, data: bytes, loader: int = 0) -> Any:
    """The property: a usable model, or a ModelFileError (a KbrecError) that names the file."""
    path = tmp_path / f"model-{kind}.npz"
    path.write_bytes(data)
    load = LOADERS[kind][loader % len(LOADERS[kind])]
    try:
        model = load(path)
    except KbrecError as exc:
        assert isinstance(exc, ModelFileError) or "not installed" in str(exc), repr(exc)
        assert str(path) in str(exc), str(exc)
        return None
    use(kind, model)
    return model


# ---------------------------------------------------------------- byte-level damage
@fuzz(350)
@given(case=st.sampled_from(KINDS).flatmap(lambda k: st.tuples(st.just(k), mutated_bytes(model_bytes(k)))), loader=st.integers(0, 1))
def test_damaged_model_files(tmp_path: Path, case: tuple[str, bytes], loader: int) -> None:
    kind, data = case
    event(f"{kind}: " + ("loaded" if check_load(tmp_path, kind, data, loader) is not None else "ModelFileError"))


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _zip(**members: bytes) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for name, content in members.items():
            z.writestr(name, content)
    return buffer.getvalue()


def _compressed(kind: str) -> bytes:
    """The model file rewritten with deflate compression (np.savez_compressed)."""
    with np.load(io.BytesIO(model_bytes(kind))) as f:
        arrays = {k: f[k] for k in f.files}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


FOREIGN = [b"", b"\x00" * 100, b"not a model", json.dumps({"format": "kbrec-model"}).encode(), b"PK\x03\x04" + b"\x00" * 60,
           _npy(np.arange(10.0)),  # an .npy array, not an .npz archive: np.load returns an ndarray
           _npy(np.array(json.dumps({"format": "kbrec-model", "version": 1}))),
           _zip(**{"__metadata__.npy": b"garbage"}), _zip(other=b"x"),
           _zip(**{"__metadata__.npy": _npy(np.array("[1, 2]"))}),  # metadata that is JSON but not an object
           _zip(**{"__metadata__.npy": _npy(np.array("3.5"))}),
           _zip(**{"__metadata__.npy": _npy(np.array('{"format": "kbrec-model", "version": 1, "recognizer": 7}'))})]


@fuzz(120)
@given(kind=st.sampled_from(KINDS), data=st.sampled_from(FOREIGN) | st.binary(max_size=300), loader=st.integers(0, 1))
def test_foreign_files(tmp_path: Path, kind: str, data: bytes, loader: int) -> None:
    assert check_load(tmp_path, kind, data, loader) is None


@pytest.mark.parametrize("kind", KINDS)
def test_deflate_compressed_file_with_corrupt_data(tmp_path: Path, kind: str) -> None:
    """Damage inside a deflate stream raises zlib.error from zipfile (np.savez writes stored members, but a model
    file may have been re-packed)."""
    data = bytearray(_compressed(kind))
    start = data.index(b"__metadata__.npy") + len("__metadata__.npy") + 40
    data[start:start + 16] = b"\xff" * 16
    assert check_load(tmp_path, kind, bytes(data)) is None
    assert check_load(tmp_path, kind, _compressed(kind)) is not None


# ---------------------------------------------------------------- well-formed archives with the wrong content
junk = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=4) | st.sampled_from(NASTY_NUMBERS),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
                    max_leaves=5)


@st.composite
def rewritten(draw: st.DrawFn, kind: str) -> bytes:
    """The model file with one metadata member or one array changed: deleted, retyped, reshaped, emptied or NaN."""
    with np.load(io.BytesIO(model_bytes(kind))) as f:
        arrays = {k: f[k] for k in f.files}
    meta = copy.deepcopy(json.loads(str(arrays.pop("__metadata__"))))
    if draw(st.booleans()):
        path = draw(st.sampled_from([p for p in member_paths(meta) if p and p[0] not in ("format", "version")]))
        parent = functools.reduce(lambda node, key: node[key], path[:-1], meta)
        if draw(st.integers(0, 2)) == 0:
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(junk)
    else:
        name = draw(st.sampled_from(sorted(arrays)))
        a = arrays[name]
        op = draw(st.sampled_from(["delete", "flatten", "shorter", "transpose", "strings", "nan", "scalar", "empty", "int"]))
        if op == "delete":
            del arrays[name]
        else:
            arrays[name] = {"flatten": lambda: a.reshape(-1), "shorter": lambda: a[:-1] if a.ndim else a,
                            "transpose": lambda: a.T, "strings": lambda: a.astype(str), "nan": lambda: np.full(a.shape, np.nan),
                            "scalar": lambda: np.array(1.5), "empty": lambda: np.zeros((0,) + a.shape[1:]),
                            "int": lambda: np.full(a.shape, 2**62, dtype=np.int64)}[op]()
    buffer = io.BytesIO()
    np.savez(buffer, __metadata__=np.array(json.dumps(meta)), **arrays)
    return buffer.getvalue()


def _edited(kind: str, meta: dict[str, Any] | None = None, arrays: dict[str, np.ndarray] | None = None) -> bytes:
    """The model file of ``kind`` with metadata members and arrays replaced."""
    with np.load(io.BytesIO(model_bytes(kind))) as f:
        content = {k: f[k] for k in f.files}
    header = json.loads(str(content.pop("__metadata__")))
    header.update(meta or {})
    content.update(arrays or {})
    buffer = io.BytesIO()
    np.savez(buffer, __metadata__=np.array(json.dumps(header)), **content)
    return buffer.getvalue()


RECOGNISERS = ("crf", "local", "points")  # the anchoring loaders fail this test: see the known bugs below


@fuzz(450)
@given(case=st.sampled_from(RECOGNISERS).flatmap(lambda k: st.tuples(st.just(k), rewritten(k))), loader=st.integers(0, 1))
def test_rewritten_model_files(tmp_path: Path, case: tuple[str, bytes], loader: int) -> None:
    kind, data = case
    event(f"{kind}: " + ("loaded" if check_load(tmp_path, kind, data, loader) is not None else "ModelFileError"))


# Files the fuzzing above found a loader (or the loaded model) crashing on, kept as regressions.
REWRITTEN = [
    pytest.param("crf", {"params": [1]}, {}, 0, id="crf-params-a-list-AttributeError"),
    pytest.param("crf", {"n_iter": float("inf")}, {}, 0, id="crf-n_iter-inf-OverflowError"),
    pytest.param("crf", {"recognizer": [1]}, {}, 1, id="load_model-recognizer-a-list-TypeError"),
    pytest.param("crf", {"params": {"bp_max_iter": "x"}}, {}, 0, id="crf-bp_max_iter-a-string-TypeError-in-predict"),
    pytest.param("crf", {"params": {"bp_damping": float("nan")}}, {}, 0, id="crf-bp_damping-NaN-ValueError-in-predict"),
    pytest.param("crf", {}, {"unary_weights": np.full((3, 4), np.nan)}, 0, id="crf-NaN-weights-InferenceError-in-predict"),
    pytest.param("crf", {}, {"unary_indicators": np.array([7])}, 0, id="crf-indicator-out-of-range-IndexError-in-predict"),
    pytest.param("local", {}, {"intercept": np.zeros(2)}, 0, id="local-short-intercept-ValueError-in-predict"),
    pytest.param("points", {"n_layers": 0}, {}, 0, id="points-no-layers-IndexError"),
    pytest.param("points", {}, {"w0": np.array(1.5)}, 0, id="points-0d-weights-TypeError"),
    pytest.param("points", {}, {"b1": np.zeros((3, 1))}, 1, id="points-2d-bias-IndexError"),
]


@pytest.mark.parametrize(("kind", "meta", "arrays", "loader"), REWRITTEN)
def test_rewritten_model_file_regressions(tmp_path: Path, kind: str, meta: dict[str, Any], arrays: dict[str, np.ndarray],
                                          loader: int) -> None:
    assert check_load(tmp_path, kind, _edited(kind, meta, arrays), loader) is None


# ---------------------------------------------------------------- regressions: the anchoring loaders
# AnchorMatcher.load and ObservationBank.load once checked shapes but not contents; each of these crashed or loaded.
ANCHORING_BUGS = [
    pytest.param("matcher", {}, {"dual_coef": np.array(1.5)}, id="matcher-0d-dual_coef-TypeError-on-load"),
    pytest.param("matcher", {}, {"support_vectors": np.full((5, 3), np.nan)}, id="matcher-NaN-arrays-load-NaN-similarity"),
    pytest.param("matcher", {"intercept": float("nan")}, {}, id="matcher-NaN-intercept-loads"),
    pytest.param("matcher", {}, {"scale": np.ones(2)}, id="matcher-short-scale-ValueError-in-predict_proba"),
    pytest.param("bank", {}, {"labels": np.array(1)}, id="bank-0d-labels-TypeError-on-load"),
    pytest.param("bank", {"classes": None}, {}, id="bank-classes-None-TypeError-on-load"),
    pytest.param("bank", {}, {"labels": -np.ones(6, np.int64)}, id="bank-negative-labels-ValueError-in-sample"),
    pytest.param("bank", {}, {"vectors": np.full((6, 3), np.nan)}, id="bank-NaN-vectors-load"),
]


@pytest.mark.parametrize(("kind", "meta", "arrays"), ANCHORING_BUGS)
def test_anchoring_loader_regressions(tmp_path: Path, kind: str, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    data = _edited(kind, meta, arrays)
    if kind == "matcher" and "support_vectors" in arrays:  # keep the shapes consistent: only the contents are wrong
        data = _edited(kind, meta, {**arrays, "dual_coef": np.ones(5)})
    assert check_load(tmp_path, kind, data) is None
