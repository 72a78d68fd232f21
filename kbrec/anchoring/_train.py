"""Training what the world model needs from synthetic data alone: the anchoring matcher (simulated observation
pairs) and a CRF whose training scenes carry realistic local confidences (sampled from a confidence bank)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from kbrec._random import RandomState, check_random_state
from kbrec.anchoring._confidence import ConfidenceBank
from kbrec.anchoring._matcher import AnchorMatcher, simulated_pairs
from kbrec.domain import DomainModel
from kbrec.features import FeatureExtractor
from kbrec.recognizers import CRFRecognizer
from kbrec.synth import SceneGenerator

__all__ = ["train_matcher", "train_crf", "with_confidences"]


def train_matcher(domain: DomainModel, *, bank: ConfidenceBank | None = None, n_scenes: int = 200,
                  random_state: RandomState = 0, **params: Any) -> AnchorMatcher:
    """Fit the anchoring SVM on pairs of simulated observations of ``n_scenes`` synthetic scenes (see
    :func:`simulated_pairs`); ``bank`` gives the observations realistic confidence vectors."""
    rng = check_random_state(random_state)
    batch = SceneGenerator(domain, random_state=rng).sample(n_scenes)
    x, y = simulated_pairs(batch.primitives.centroid, batch.primitives.extents, batch.labels, batch.scene_of, bank,
                           random_state=rng)
    return AnchorMatcher(random_state=rng, **params).fit(x, y)


def with_confidences(batch: Any, bank: ConfidenceBank, random_state: RandomState = None) -> Any:
    """The batch with a confidence vector per object, drawn from the bank for its true class."""
    return replace(batch, confidence=bank.sample(batch.labels, random_state))


def train_crf(domain: DomainModel, *, n_scenes: int = 1500, bank: ConfidenceBank | None = None,
              random_state: RandomState = 0, feature_set: str | None = None, **params: Any) -> CRFRecognizer:
    """A CRF trained on synthetic scenes; with ``bank``, every training object carries a local confidence vector as
    the recogniser would give it, so the CRF learns how far to trust them (Eq. 6)."""
    rng = check_random_state(random_state)
    batch = SceneGenerator(domain, random_state=rng).sample(n_scenes)
    if bank is not None:
        batch = with_confidences(batch, bank, rng)
    graphs = FeatureExtractor(domain, feature_set).transform(batch)
    model = CRFRecognizer(random_state=int(rng.integers(2**31)), **params)
    return model.fit(graphs)
