"""The local (per-object, context-free) point recogniser: a scikit-learn MLP on segment descriptors with
temperature-scaled probabilities, and the rendered synthetic data it is trained on.

Its confidence vectors are what the CRF's unary uses (Eq. 6 of the online method) and what the scene file's
``confidence`` field holds. It follows the recogniser contract on GraphFeatures whose node features are
:data:`DESCRIPTOR_NAMES`, and registers as the ``points`` plugin.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar
from sklearn.exceptions import ConvergenceWarning as SklearnConvergenceWarning
from sklearn.neural_network import MLPClassifier

from kbrec._errors import ConvergenceWarning, ModelFileError
from kbrec._random import RandomState, check_random_state
from kbrec.domain import DomainModel
from kbrec.features import GraphFeatures
from kbrec.geometry import Primitives, horizontal_extents
from kbrec.perception._descriptors import DESCRIPTOR_NAMES, describe_segments, descriptor_graphs
from kbrec.perception._params import SegmentationParams, default_params
from kbrec.perception._render import render_scene, scene_camera
from kbrec.perception._segment import segment
from kbrec.scenes import SceneBatch
from kbrec.perception._cloud import CloudError
from kbrec.perception._truth import match_truth
from kbrec.recognizers import ModelFileEstimator, Standardizer, TrainingReport, check_graphs, check_params
from kbrec.recognizers.model_file import float_array

__all__ = ["PointCloudRecognizer", "RenderedObjects", "rendered_objects", "train_point_recognizer", "upright_frame"]


def _softmax(z: NDArray[np.float64]) -> NDArray[np.float64]:
    z = z - z.max(axis=1, keepdims=True)
    p = np.exp(z)
    return p / p.sum(axis=1, keepdims=True)


class PointCloudRecognizer(ModelFileEstimator):
    """Classifies each segment from its point descriptors alone and gives calibrated class probabilities.

    A multi-layer perceptron (scikit-learn) on standardised descriptors; a share of the training objects is held
    out to fit one softmax temperature (Guo et al. 2017) so that the probabilities are calibrated.

    Parameters
    ----------
    hidden : tuple of int, default=(64,)
        Hidden layer sizes.
    alpha : float, default=1.0
        L2 penalty; strong, because rendered training objects are many views of few shapes (it also keeps the
        probabilities close to calibrated before the temperature).
    max_iter : int, default=1000
    calibration_fraction : float, default=0.2
        Share of the training objects held out for the temperature (0 keeps the temperature at 1).
    random_state : int, Generator or None, default=None

    Attributes
    ----------
    classes_, unary_names_ : tuple of str
    temperature_ : float
    n_iter_ : int

    Model files: ``save(path, *, domain=None, segmentation=None)`` and ``PointCloudRecognizer.load(path, *,
    domain=None)`` (:class:`~kbrec.recognizers.ModelFileEstimator`).
    """

    _constraints = {"alpha": (0.0, None), "max_iter": (1, None), "calibration_fraction": (0.0, 0.5)}
    _kind, _what, _domain_check = "points", "a point recogniser", "classes"
    _fitted = ("classes_", "unary_names_", "scaler_", "weights_", "biases_", "temperature_")

    def __init__(self, *, hidden: tuple[int, ...] = (64,), alpha: float = 1.0, max_iter: int = 1000,
                 calibration_fraction: float = 0.2, random_state: RandomState = None) -> None:
        self.hidden = hidden
        self.alpha = alpha
        self.max_iter = max_iter
        self.calibration_fraction = calibration_fraction
        self.random_state = random_state

    # ------------------------------------------------------------- fitting
    def fit(self, graphs: GraphFeatures, labels: NDArray[np.int64] | None = None) -> PointCloudRecognizer:
        check_params(self)
        if not (isinstance(self.hidden, (tuple, list)) and self.hidden and all(isinstance(h, int) and h > 0 for h in self.hidden)):
            raise ValueError(f"The 'hidden' parameter of PointCloudRecognizer must be a non-empty tuple of positive ints. Got {self.hidden!r}.")
        y = np.asarray(graphs.labels if labels is None else labels, dtype=np.int64)
        keep = y >= 0
        if keep.sum() < 2 or len(np.unique(y[keep])) < 2:
            raise ValueError("PointCloudRecognizer needs labelled objects of at least two classes to fit")
        rng = check_random_state(self.random_state)
        self.classes_ = tuple(graphs.class_names)
        self.unary_names_ = tuple(graphs.unary_names)
        x_all, y_all = graphs.node_features[keep], y[keep]
        self.scaler_ = Standardizer.fit(x_all)
        x_all = self.scaler_.transform(x_all)
        order = rng.permutation(len(y_all))
        n_cal = int(round(self.calibration_fraction * len(y_all)))
        cal, train = order[:n_cal], order[n_cal:]
        model = MLPClassifier(hidden_layer_sizes=tuple(self.hidden), alpha=self.alpha, max_iter=self.max_iter,
                              random_state=int(rng.integers(2**31)))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SklearnConvergenceWarning)
            model.fit(x_all[train], y_all[train])
        if any(issubclass(w.category, SklearnConvergenceWarning) for w in caught):
            warnings.warn(ConvergenceWarning(f"the point recogniser's MLP did not converge in {self.max_iter} iterations; "
                                             "raise max_iter or alpha"), stacklevel=2)
        k = len(self.classes_)
        self.weights_ = [np.asarray(w, float) for w in model.coefs_]
        self.biases_ = [np.asarray(b, float) for b in model.intercepts_]
        # Map scikit-learn's output columns (the classes it saw) onto all classes; unseen classes are never predicted.
        w_out, b_out = np.zeros((self.weights_[-1].shape[0], k)), np.full(k, -1e3)
        seen = model.classes_
        if len(seen) == 2:  # binary: one logistic output
            w_out[:, seen[1]], b_out[seen[1]] = self.weights_[-1][:, 0], self.biases_[-1][0]
            b_out[seen[0]] = 0.0
        else:
            w_out[:, seen], b_out[seen] = self.weights_[-1], self.biases_[-1]
        self.weights_[-1], self.biases_[-1] = w_out, b_out
        self.temperature_ = 1.0
        if n_cal >= 10:
            z = self._logits(x_all[cal])
            yc = y_all[cal]

            def nll(log_t: float) -> float:
                p = _softmax(z / np.exp(log_t))
                return float(-np.mean(np.log(np.maximum(p[np.arange(len(yc)), yc], 1e-12))))

            self.temperature_ = float(np.exp(minimize_scalar(nll, bounds=(-3.0, 3.0), method="bounded").x))
        self.n_iter_ = int(model.n_iter_)
        return self

    def _logits(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        for w, b in zip(self.weights_[:-1], self.biases_[:-1]):
            z = np.maximum(z @ w + b, 0.0)
        return z @ self.weights_[-1] + self.biases_[-1]

    def predict_proba(self, graphs: GraphFeatures) -> NDArray[np.float64]:
        self._check_fitted()
        check_graphs(self, graphs)
        if len(graphs.node_features) == 0:
            return np.zeros((0, len(self.classes_)))
        return _softmax(self._logits(self.scaler_.transform(graphs.node_features.copy())) / self.temperature_)

    def predict(self, graphs: GraphFeatures) -> NDArray[np.int64]:
        return np.argmax(self.predict_proba(graphs), axis=1)

    # ------------------------------------------------------------- model files (save and load: ModelFileEstimator)
    def _state(self, *, segmentation: SegmentationParams | None = None) -> tuple[dict[str, Any], dict[str, NDArray]]:
        """``save(path, *, domain=None, segmentation=None)``: ``segmentation`` records the segmentation it was
        trained on."""
        meta = {"n_layers": len(self.weights_), "temperature": self.temperature_,
                "segmentation": None if segmentation is None else {"mode": segmentation.mode, "voxel_size": segmentation.voxel_size}}
        arrays = {**{f"w{i}": w for i, w in enumerate(self.weights_)}, **{f"b{i}": b for i, b in enumerate(self.biases_)},
                  **self.scaler_.to_arrays("unary")}
        return meta, arrays

    def _restore(self, meta: dict[str, Any], arrays: dict[str, NDArray]) -> None:
        self.temperature_ = float(meta["temperature"])
        n = int(meta["n_layers"])
        if n < 1:
            raise ValueError(f"n_layers is {n}")
        self.weights_ = [float_array(arrays, f"w{i}", 2) for i in range(n)]
        self.biases_ = [float_array(arrays, f"b{i}", 1) for i in range(n)]
        self.scaler_ = Standardizer.from_arrays(arrays, "unary")
        shapes_ok = self.weights_[0].shape[0] == self.scaler_.n_out and self.weights_[-1].shape[1] == len(self.classes_) \
            and all(a.shape[1] == b.shape[0] for a, b in zip(self.weights_[:-1], self.weights_[1:])) \
            and all(w.shape[1] == len(b) for w, b in zip(self.weights_, self.biases_))
        if not shapes_ok or not (np.isfinite(self.temperature_) and self.temperature_ > 0):
            raise ModelFileError("point-recogniser arrays have inconsistent shapes; the file is corrupt: train it again")
        self.segmentation_ = meta.get("segmentation")
        self.n_iter_ = 0


# ---------------------------------------------------------------- rendered training data
@dataclass(frozen=True)
class RenderedObjects:
    """Descriptors of segments recovered from rendered synthetic frames, labelled with their true class.

    Attributes
    ----------
    graphs : GraphFeatures
        Descriptors (one node per matched segment), labels and class names; ``node_ptr`` groups them by frame.
    scene_of : ndarray of int, shape (n_objects,)
        The synthetic scene each object came from (for grouped splits).
    visible_points : ndarray of int, shape (n_objects,)
        Sensor returns of the object the segment matched.
    frames, failed_frames : int
    extent_ratio : ndarray of shape (n_objects, 3)
        Perceived / true (length, width, height) of each object: how much of it a partial view shows.
    offset : ndarray of shape (n_objects, 3)
        Perceived minus true centroid in the true object's (length, width, up) frame.
    scenes : SceneBatch or None
        The same segments as perceived scenes, one per frame (boxes or patches as segmented, the frame's support,
        true labels): what a CRF meets on the robot, for training it.
    """

    graphs: GraphFeatures
    scene_of: NDArray[np.int64]
    visible_points: NDArray[np.int64]
    frames: int
    failed_frames: int
    extent_ratio: NDArray[np.float64] | None = None
    offset: NDArray[np.float64] | None = None
    scenes: Any = None


def upright_frame(p: Primitives) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(length, width, height) and the (n, 3, 3) frame whose columns are the length axis, the width axis and up."""
    rows = np.arange(len(p))
    vertical = np.argmax(np.abs(p.axes[:, 2, :]), axis=1)
    ext = np.where(np.arange(3)[None, :] == vertical[:, None], -np.inf, p.extents)
    first = np.argmax(ext, axis=1)
    length_axis = p.axes[rows, :, first]
    length_axis[:, 2] = 0.0
    norm = np.linalg.norm(length_axis, axis=1, keepdims=True)
    length_axis = np.where(norm > 1e-9, length_axis / np.maximum(norm, 1e-12), np.array([1.0, 0.0, 0.0]))
    up = np.broadcast_to([0.0, 0.0, 1.0], length_axis.shape)
    frame = np.stack([length_axis, np.cross(up, length_axis), up], axis=2)
    return np.stack(horizontal_extents(p), axis=1), frame


def rendered_objects(domain: DomainModel, n_scenes: int, *, views: int = 2, params: SegmentationParams | None = None,
                     random_state: RandomState = None, progress: Any = None) -> RenderedObjects:
    """Generate ``n_scenes`` synthetic scenes, render each from ``views`` directions, segment the clouds, and keep
    the segments that match a true object (IoU >= 0.5) with that object's class.

    ``progress`` is called with the number of frames done (e.g. a tqdm bar's ``update``).
    """
    from kbrec.synth import SceneGenerator

    rng = check_random_state(random_state)
    params = default_params(domain) if params is None else params
    batch = SceneGenerator(domain, random_state=rng).sample(n_scenes)
    rows, labels, scene_of, visible, ptr, ratios, offsets, frames = [], [], [], [], [0], [], [], []
    failed = 0
    for s in range(batch.n_scenes):
        start = rng.uniform(0, 2 * np.pi)
        for v in range(views):
            camera = scene_camera(batch, s, azimuth=start + 2 * np.pi * v / views)
            frame = render_scene(batch, domain, camera, scene=s, random_state=rng)
            seen, pose = frame.sensor_view()
            try:
                seg = segment(seen, params, transform=pose, random_state=rng)
            except CloudError:
                failed += 1
                continue
            quality = match_truth(seg, frame.visible_points)
            ok = quality.segment_object >= 0
            if ok.any():
                desc = describe_segments(seg, voxel_size=params.voxel_size, viewpoint=camera.position)
                obj = quality.segment_object[ok]
                rows.append(desc[ok])
                labels.append(batch.labels[batch.node_ptr[s] + obj])
                scene_of.append(np.full(int(ok.sum()), s))
                visible.append(frame.visible_points[obj])
                ptr.append(ptr[-1] + int(ok.sum()))
                seen_ext, _ = upright_frame(seg.scene.primitives.take(np.flatnonzero(ok)))
                true_ext, true_frame = upright_frame(batch.primitives.take(batch.node_ptr[s] + obj))
                ratios.append(seen_ext / np.maximum(true_ext, 1e-6))
                delta = seg.scene.primitives.centroid[ok] - batch.primitives.centroid[batch.node_ptr[s] + obj]
                offsets.append(np.einsum("nji,nj->ni", true_frame, delta))
                frames.append(_labelled_frame(seg.scene, np.flatnonzero(ok), labels[-1], batch.class_names,
                                              f"{batch.scene_ids[s]}-view{v}"))
            if progress is not None:
                progress(1)
    x = np.concatenate(rows) if rows else np.zeros((0, len(DESCRIPTOR_NAMES)))
    y = np.concatenate(labels) if labels else np.zeros(0, np.int64)
    graphs = descriptor_graphs(x, y, class_names=batch.class_names, node_ptr=np.array(ptr, np.int64))
    return RenderedObjects(graphs, np.concatenate(scene_of) if scene_of else np.zeros(0, np.int64),
                           np.concatenate(visible) if visible else np.zeros(0, np.int64), n_scenes * views, failed,
                           np.concatenate(ratios) if ratios else np.zeros((0, 3)),
                           np.concatenate(offsets) if offsets else np.zeros((0, 3)),
                           SceneBatch.concatenate(frames) if frames else None)


def _labelled_frame(scene: SceneBatch, keep: NDArray[np.intp], labels: NDArray[np.int64], class_names: tuple[str, ...],
                    scene_id: str) -> SceneBatch:
    """The segments ``keep`` of a one-frame segmentation as a labelled scene of the domain's classes."""
    return SceneBatch.one_scene(scene_id=scene_id, primitives=scene.primitives.take(keep), object_ids=scene.object_ids[keep],
                                labels=labels, measured={k: v[keep] for k, v in scene.measured.items()},
                                track_ids=scene.track_ids[keep], supports=scene.supports, class_names=class_names)


def train_point_recognizer(domain: DomainModel, *, n_scenes: int = 120, views: int = 2,
                           params: SegmentationParams | None = None, random_state: RandomState = 0,
                           progress: Any = None, **model_params: Any) -> tuple[PointCloudRecognizer, TrainingReport]:
    """Render ``n_scenes`` synthetic scenes from ``views`` directions, segment them, and fit a
    :class:`PointCloudRecognizer` on the segments that match a true object. Returns the model and a report."""
    rng = check_random_state(random_state)
    start = time.perf_counter()
    data = rendered_objects(domain, n_scenes, views=views, params=params, random_state=rng, progress=progress)
    seconds_data = time.perf_counter() - start
    if len(data.graphs.labels) == 0:
        raise CloudError(f"no segment of {data.frames} rendered frames matched an object; check the segmentation parameters")
    model = PointCloudRecognizer(random_state=int(rng.integers(2**31)), **model_params)
    start = time.perf_counter()
    model.fit(data.graphs)
    seconds_fit = time.perf_counter() - start
    accuracy = float(np.mean(model.predict(data.graphs) == data.graphs.labels))
    report = TrainingReport(f"{data.frames} frames rendered from {n_scenes} synthetic scenes of {domain.name} "
                            f"({data.failed_frames} unusable)", n_scenes, len(data.graphs.labels), 0, "point descriptors",
                            DESCRIPTOR_NAMES, (), seconds_data, seconds_fit,
                            model.n_iter_, accuracy)
    return model, report
