"""Screening a scene file's measured features against the ontology, before a model trained on synthetic scenes
recognises them.

A measured feature (planarity, colour variation) is defined by the user's sensor pipeline, and may not mean what
the ontology means by it: the Robot@Home planarity is an eigenvalue ratio (walls about 0.2) where the home ontology
means a plane-fit inlier ratio (walls 0.95 +- 0.05). A model trained on the ontology's synthetic scenes then
reads every real wall as something else. So, for a whole file, each measured feature faces a test of two models:

- M1, the ontology explains it: an object's value follows the typical value of its class, the class being what the
  model infers from the object's *other* features (``sum_c p(c | x without f) N(f; mu_c, sigma_c)``);
- M0, the value is unrelated to the classes: its density is the file's own distribution of the feature (a
  leave-one-out Gaussian kernel density, which favours M0, so a feature is kept only when the ontology does
  better than the data's own shape).

A feature whose class values ``kbrec refine`` estimated from labelled sensor data (``kbrec:sampleCount``) is in the
sensor's definition by construction and is not screened.

When M0 explains the file's values better (the log Bayes factor per object is below 0), the feature is set aside:
the model recognises without it, as it learned to (synthetic training hides measured features at random), and the
report says so, with what to do: map the feature (``--feature-map``) or fit the ontology to the sensor
(``kbrec refine``). Features are screened one at a time, worst first, each with those already set aside masked.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

from kbrec.features import FeatureExtractor, log_shaped
from kbrec.scenes import SceneBatch

__all__ = ["FeatureScreen", "MIN_OBJECTS", "mask_measured", "screen_measured"]

MIN_OBJECTS = 30
"""Fewer objects with a value than this say too little about a feature's distribution: it is kept, unscreened."""
_CLIP = 10.0  # nats: one object's log ratio counts at most this much either way


@dataclass(frozen=True, kw_only=True)
class FeatureScreen:
    """The test of one measured feature on one file."""

    feature: str
    objects: int
    log_bayes_factor: float | None   # per object; None when there were too few objects to test
    set_aside: bool
    fitted: bool = False             # the classes' values of it were estimated from sensor data (kbrec refine)

    def note(self) -> str:
        if self.fitted:
            return (f"measured feature {self.feature!r}: the ontology's values of it were fitted to labelled sensor "
                    "data (kbrec refine); used as the sensor defines it, untested")
        if self.objects == 0:
            return (f"measured feature {self.feature!r}: no object carries it; recognised without it (the model "
                    "learned what its absence means)")
        if self.log_bayes_factor is None:
            return f"measured feature {self.feature!r}: only {self.objects} objects carry it; used as given, untested"
        if not self.set_aside:
            return (f"measured feature {self.feature!r}: its values follow the ontology's classes "
                    f"({self.log_bayes_factor:+.2f} nats per object over values unrelated to them); used")
        return (f"measured feature {self.feature!r} set aside: on these {self.objects} objects its values follow the "
                f"ontology's classes worse than values unrelated to them ({self.log_bayes_factor:+.2f} nats per "
                "object), so the sensor likely defines it differently; recognised without it. Map it with "
                "--feature-map or fit the ontology to the sensor with kbrec refine")


def _loo_kde(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Leave-one-out log-density of each value under a Gaussian kernel density of the others (Silverman's width)."""
    n = len(t)
    spread = min(np.std(t), (np.percentile(t, 75) - np.percentile(t, 25)) / 1.349) or np.std(t)
    width = max(0.9 * spread * n ** -0.2, 1e-3 * (np.ptp(t) or 1.0))
    d = (t[:, None] - t[None, :]) / width
    log_k = -0.5 * d * d - np.log(width * np.sqrt(2 * np.pi))
    np.fill_diagonal(log_k, -np.inf)
    return logsumexp(log_k, axis=1) - np.log(n - 1)


def mask_measured(batch: SceneBatch, names: list[str]) -> SceneBatch:
    """``batch`` with the measured features ``names`` missing for every object."""
    if not names:
        return batch
    return replace(batch, measured={k: (np.full_like(v, np.nan) if k in names else v) for k, v in batch.measured.items()})


def _log_bayes_factor(model, extractor: FeatureExtractor, batch: SceneBatch, column: int, aside: list[str]) -> tuple[int, float | None]:
    """(objects with a value, mean log p_M1 - log p_M0 per object) of unary feature ``column``."""
    feature = extractor.unary_features[column]
    values = extractor.unary(batch)[:, column]
    have = np.isfinite(values)
    if have.sum() < MIN_OBJECTS:
        return int(have.sum()), None
    cv = extractor.class_values
    b = int(np.flatnonzero(cv.columns == column)[0])
    t = log_shaped(values[have, None], np.array([feature.log_scale]))[:, 0]
    posterior = model.predict_proba(extractor.transform(mask_measured(batch, [*aside, feature.name])))[have]
    log_m0 = _loo_kde(t)
    defined = cv.defined[:, b]
    mean, std = cv.mean[defined, b], cv.std[defined, b]
    log_normal = -0.5 * ((t[:, None] - mean) / std) ** 2 - np.log(std * np.sqrt(2 * np.pi))
    with np.errstate(divide="ignore"):
        parts = [np.log(posterior[:, defined]) + log_normal]
        rest = posterior[:, ~defined].sum(axis=1)
        if (~defined).any():  # a class without a typical value of the feature: no knowledge, the file's own density
            parts.append((np.log(rest) + log_m0)[:, None])
        log_m1 = logsumexp(np.concatenate(parts, axis=1), axis=1)
    return int(have.sum()), float(np.mean(np.clip(log_m1 - log_m0, -_CLIP, _CLIP)))


def screen_measured(model, extractor: FeatureExtractor, batch: SceneBatch) -> tuple[list[FeatureScreen], SceneBatch]:
    """Screen the measured unary features of ``extractor``'s set on ``batch`` (see the module docstring).

    Returns the screens and ``batch`` with the set-aside features masked (missing). Only features with class values
    (``kbrec:correspondsToProperty``) and a model of the ontology representation can be screened; a measured
    feature that no object carries gets a screen that says so.
    """
    cv = extractor.class_values
    if cv is None:
        return [], batch
    screened = set(cv.columns.tolist())
    # a property whose class values kbrec refine estimated from labelled sensor data is in the sensor's definition
    fitted = {tv.property_iri for tv in extractor.domain.typical_values if tv.samples > 0}
    final: dict[str, FeatureScreen] = {}
    for f in extractor.unary_features:
        values = batch.measured.get(f.name)
        if f.measured and (values is None or not np.isfinite(values).any()):
            final[f.name] = FeatureScreen(feature=f.name, objects=0, log_bayes_factor=None, set_aside=False)
        elif f.measured and f.property_iri in fitted:
            objects = int(np.isfinite(values).sum())
            final[f.name] = FeatureScreen(feature=f.name, objects=objects, log_bayes_factor=None, set_aside=False, fitted=True)
    candidates = [j for j, f in enumerate(extractor.unary_features) if f.measured and j in screened
                  and f.name not in final]
    aside: list[str] = []
    while candidates:
        tested = {j: _log_bayes_factor(model, extractor, batch, j, aside) for j in candidates}
        worst = min(candidates, key=lambda j: tested[j][1] if tested[j][1] is not None else np.inf)
        for j, (objects, bf) in tested.items():
            name = extractor.unary_features[j].name
            final[name] = FeatureScreen(feature=name, objects=objects, log_bayes_factor=bf, set_aside=False)
        objects, bf = tested[worst]
        if bf is None or bf >= 0:
            break
        name = extractor.unary_features[worst].name
        final[name] = FeatureScreen(feature=name, objects=objects, log_bayes_factor=bf, set_aside=True)
        aside.append(name)
        candidates.remove(worst)
    return list(final.values()), mask_measured(batch, aside)
