"""Training a recogniser for a domain: on synthetic scenes sampled from its ontology, or on labelled scene files."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kbrec._random import RandomState
from kbrec.domain import DomainModel
from kbrec.features import FeatureExtractor, GraphFeatures
from kbrec.recognizers._registry import Recognizer, get_recognizer
from kbrec.scenes import FeatureMap, SceneBatch, read_scenes
from kbrec.synth import MISSING_RATE, SceneGenerator, hide_measured

__all__ = ["TrainingReport", "train"]


@dataclass(frozen=True)
class TrainingReport:
    """What training did: data, features, times and training accuracy."""

    source: str
    n_scenes: int
    n_nodes: int
    n_edges: int
    feature_set: str
    unary_names: tuple[str, ...]
    pairwise_names: tuple[str, ...]
    seconds_data: float
    seconds_fit: float
    n_iter: int
    training_accuracy: float

    def format(self) -> str:
        def names(items: tuple[str, ...]) -> str:
            return ", ".join(items) if len(items) <= 12 else f"{items[0]}, {items[1]}, ..., {items[-1]}"

        return (f"trained on {self.n_scenes} scenes ({self.n_nodes} objects, {self.n_edges} edges) from {self.source}\n"
                f"  features {self.feature_set}: {len(self.unary_names)} unary ({names(self.unary_names)}), "
                f"{len(self.pairwise_names)} pairwise ({names(self.pairwise_names) or 'none'})\n"
                f"  data {self.seconds_data:.2f} s, fit {self.seconds_fit:.2f} s ({self.n_iter} iterations), "
                f"training accuracy {100 * self.training_accuracy:.1f} %")


def _scene_batches(domain: DomainModel, scenes: str | Path, feature_map: FeatureMap | None = None) -> SceneBatch:
    def resolve(label: str) -> str:
        try:
            return domain.resolve_class(label).name
        except KeyError:
            return label

    return read_scenes(scenes, classes=domain.class_names, resolve_label=resolve, domain=domain, feature_map=feature_map)


def train(domain: DomainModel, *, scenes: str | Path | None = None, n_scenes: int = 1500, random_state: RandomState = 0,
          feature_set: str | None = None, recognizer: str | Recognizer = "crf", representation: str = "ontology",
          missing_rate: float = MISSING_RATE, feature_map: FeatureMap | None = None,
          **params: Any) -> tuple[Recognizer, TrainingReport, GraphFeatures]:
    """Fit a recogniser on ``scenes`` (a labelled scene file) or on ``n_scenes`` synthetic scenes of ``domain``.

    Synthetic training hides each measured feature value at random with probability ``missing_rate``, so that
    the model learns what absence means (``kbrec.synth.hide_measured``). The model's ``training_source_`` says
    what it was trained on ('synthetic' or the scene file), which decides whether recognition screens measured
    features against the ontology (``kbrec.evaluation.screen_measured``)."""
    start = time.perf_counter()
    extractor = FeatureExtractor(domain, feature_set, representation=representation)
    if scenes is not None:
        batch, source = _scene_batches(domain, scenes, feature_map), str(scenes)
    else:
        generator = SceneGenerator(domain, random_state=random_state)
        batch = hide_measured(generator.sample(n_scenes), missing_rate, random_state=random_state)
        source = f"{n_scenes} synthetic scenes of {domain.name} (seed {random_state})"
    graphs = extractor.transform(batch)
    data_seconds = time.perf_counter() - start
    model = get_recognizer(recognizer, **params)
    if getattr(model, "random_state", 0) is None:
        model.random_state = random_state  # type: ignore[attr-defined]  # one seed for data and model
    start = time.perf_counter()
    model.fit(graphs)
    model.training_source_ = "synthetic" if scenes is None else str(scenes)  # type: ignore[attr-defined]
    fit_seconds = time.perf_counter() - start
    accuracy = float(np.mean(model.predict(graphs) == graphs.labels)) if len(graphs.labels) else float("nan")
    report = TrainingReport(source, batch.n_scenes, batch.n_nodes, len(graphs.edges), extractor.feature_set.notation,
                            graphs.unary_names, graphs.pairwise_names, data_seconds, fit_seconds,
                            int(getattr(model, "n_iter_", 0)), accuracy)
    return model, report, graphs
