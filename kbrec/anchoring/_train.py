"""Training what the world model needs from synthetic data alone: the anchoring matcher (simulated observation
pairs) and a CRF whose training scenes carry realistic local confidences (sampled from a confidence bank)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from kbrec._random import RandomState, check_random_state
from kbrec.anchoring._observations import ObservationBank
from kbrec.anchoring._matcher import AnchorMatcher, simulated_pairs
from kbrec.domain import DomainModel
from kbrec.features import FeatureExtractor
from kbrec.recognizers import CRFRecognizer
from kbrec.scenes import SceneBatch
from kbrec.synth import SceneGenerator

__all__ = ["train_matcher", "train_crf"]


def train_matcher(domain: DomainModel, *, bank: ObservationBank | None = None, n_scenes: int = 200,
                  random_state: RandomState = 0, **params: Any) -> AnchorMatcher:
    """Fit the anchoring SVM on pairs of simulated observations of ``n_scenes`` synthetic scenes (see
    :func:`simulated_pairs`); ``bank`` gives the observations realistic confidence vectors."""
    rng = check_random_state(random_state)
    batch = SceneGenerator(domain, random_state=rng).sample(n_scenes)
    x, y = simulated_pairs(batch.primitives.centroid, batch.primitives.extents, batch.labels, batch.scene_of, bank,
                           random_state=rng)
    return AnchorMatcher(random_state=rng, **params).fit(x, y)


def train_crf(domain: DomainModel, *, n_scenes: int = 1500, bank: ObservationBank | None = None,
              confidences: bool = True, random_state: RandomState = 0, feature_set: str | None = None,
              perceived: SceneBatch | None = None, **params: Any) -> CRFRecognizer:
    """A CRF trained on synthetic scenes. With ``bank`` every training object is perceived as perception would
    perceive it: a partial-view box and (with ``confidences``) a local confidence vector, so the CRF learns how far
    to trust both (Eq. 6). ``perceived`` adds scenes as perception really delivered them (segmented rendered frames
    with held-out local confidences, e.g. the bank's own frames): partial supports, merged and cut boxes."""
    rng = check_random_state(random_state)
    batch = SceneGenerator(domain, random_state=rng).sample(n_scenes)
    if bank is not None:
        batch = bank.perceive(batch, rng, confidence=confidences)
    if perceived is not None:
        extra = perceived if confidences else replace(perceived, confidence=None)
        if not confidences:
            batch = replace(batch, confidence=None)
        elif extra.confidence is None or batch.confidence is None:
            raise ValueError("perceived scenes and the bank-perceived synthetic scenes must both carry confidences")
        batch = SceneBatch.concatenate([batch, extra])
    graphs = FeatureExtractor(domain, feature_set).transform(batch)
    model = CRFRecognizer(random_state=int(rng.integers(2**31)), **params)
    return model.fit(graphs)
