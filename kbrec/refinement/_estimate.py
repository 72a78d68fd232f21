"""What labelled scenes say about a domain: every typical value, relation frequency, occurrence, value correlation
and neighbour affinity, re-estimated.

Values are measured the way recognition measures them: a unary feature that corresponds to a typical-value property
(``kbrec:correspondsToProperty``) gives that property's value per object, a value the scene file carries under the
feature's name winning over the computation (so measured features keep the sensor's own definition); properties no
feature measures are read off the boxes (length, width and height of the box, height of its centroid). Positive
scale-free properties (``kbrec:logScale``) are estimated on a log scale. Relations are decided with the tests the
generator's placement satisfies (``kbrec.synth.relation_holds``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from kbrec.domain import DomainModel, QualitativeValue, TypicalProperty, TypicalValue, local_name
from kbrec.features import FeatureContext, unary_values
from kbrec.geometry import radius_along
from kbrec.refinement._affinities import AffinityChange, refine_affinities
from kbrec.refinement._correlations import CorrelationChange, refine_correlations
from kbrec.refinement._statistics import (DEFAULT_PRIOR_WEIGHT, conflict_weight, pool_normal, pool_probability,
                                          probability_conflict_weight, robust_location_spread)
from kbrec.scenes import SceneBatch
from kbrec.synth import relation_holds, relation_kind, value_quantiles

__all__ = ["ValueChange", "RelationChange", "OccurrenceChange", "Refinement", "estimate_refinement", "FIT_RATIO",
           "FIT_PROBABILITY", "LOG_NORMAL_AS_NORMAL", "QUANTILE_LEVELS"]

FIT_RATIO = 1.25
"""A qualitative variability fits an estimated deviation when their ratio is within this factor either way."""
LOG_NORMAL_AS_NORMAL = 0.25
"""A log-scale value keeps only its qualitative variability (a normal) while that normal's deviation is at most this
share of the value; wider, an exact geometric deviation is written, and the generator samples the log-normal."""
FIT_PROBABILITY = 0.05
"""A qualitative frequency fits an estimated probability within this absolute difference."""
QUANTILE_LEVELS = (0.02, 0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 0.98)
"""The probabilities at which a refined value's distribution is written (``kbrec:quantiles``)."""
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, kw_only=True)
class ValueChange:
    """One typical value re-estimated: before, the data (``n`` objects), after. ``log_scale`` values are compared
    as logarithms (``location`` and ``spread`` of the data are then those of the logarithm)."""

    class_name: str
    class_iri: str
    property_iri: str
    unit: str
    log_scale: bool
    n: int
    location: float
    spread: float
    old: TypicalValue
    mean: float
    std: float
    variability: str
    exact_std: float | None
    exact_gsd: float | None
    samples: int
    weight: float
    values: NDArray[np.float64] = field(repr=False)
    quantiles: tuple[tuple[float, float], ...] | None = None

    @property
    def property_name(self) -> str:
        return local_name(self.property_iri)

    @property
    def shift(self) -> float:
        """How far the typical value moved, in the old deviations (on the log scale for log-scale properties)."""
        if self.log_scale and self.old.mean > 0 and self.mean > 0:
            old_log_std = self.old.log_std if self.old.log_std is not None else math.log1p(self.old.std / self.old.mean)
            return abs(math.log(self.mean / self.old.mean)) / max(old_log_std, 1e-9)
        return abs(self.mean - self.old.mean) / max(self.old.std, 1e-9)


@dataclass(frozen=True, kw_only=True)
class RelationChange:
    """One relation's probability re-estimated: of ``n`` subject objects with a partner in their scene, ``hits``
    stood in the relation to one."""

    subject_iri: str
    property_iri: str
    object_iri: str
    n: int
    hits: int
    old_frequency: str
    old_probability: float
    probability: float
    frequency: str
    exact: float | None
    samples: int
    weight: float


@dataclass(frozen=True, kw_only=True)
class OccurrenceChange:
    """How often a class occurs (``present`` of ``n`` scenes) and repeats (``extra`` further instances in the scenes
    it occurs in), before and after."""

    class_iri: str
    n: int
    present: int
    extra: int
    old_occurrence: str | None
    old_occurrence_probability: float
    occurrence_probability: float
    occurrence: str
    exact_occurrence: float | None
    old_max_instances: int
    max_instances: int
    old_repetition_probability: float
    repetition_probability: float
    repetition: str
    exact_repetition: float | None
    occurrence_samples: int
    repetition_samples: int
    occurrence_weight: float
    repetition_weight: float


@dataclass(frozen=True, kw_only=True)
class Refinement:
    """Everything a refinement changes, with the data behind it; ``kbrec.refinement.write_refined`` writes it."""

    domain: DomainModel
    prior_weight: float
    n_scenes: int
    n_objects: int
    values: tuple[ValueChange, ...]
    relations: tuple[RelationChange, ...]
    occurrences: tuple[OccurrenceChange, ...]
    correlations: tuple[CorrelationChange, ...] = ()
    affinities: tuple[AffinityChange, ...] = ()

    def largest(self, k: int = 10) -> list[ValueChange]:
        """The ``k`` typical values that moved most, in their old deviations."""
        return sorted(self.values, key=lambda c: -c.shift)[:k]


def _nearest_level(levels: tuple[QualitativeValue, ...], target: float, spread_of: Callable[[QualitativeValue], float],
                   prefer: str) -> tuple[QualitativeValue, bool]:
    """The qualitative value whose spread is nearest ``target`` (ratio), and whether it fits; ``prefer`` (the old
    level) is kept when it fits."""
    def ratio(q: QualitativeValue) -> float:
        s = spread_of(q)
        if s <= 0 or target <= 0:
            return 0.0 if s == target else math.inf
        return abs(math.log(s / target))

    limit = math.log(FIT_RATIO)
    old = next((q for q in levels if q.iri == prefer), None)
    if old is not None and ratio(old) <= limit:
        return old, True
    best = min(levels, key=ratio)
    return best, ratio(best) <= limit


def _nearest_probability(levels: tuple[QualitativeValue, ...], p: float, prefer: str | None, which: str) -> tuple[QualitativeValue, bool]:
    def gap(q: QualitativeValue) -> float:
        return abs((q.relation_probability if which == "relation" else q.occurrence_probability) - p)

    old = next((q for q in levels if q.iri == prefer), None)
    if old is not None and gap(old) <= FIT_PROBABILITY:
        return old, True
    best = min(levels, key=gap)
    return best, gap(best) <= FIT_PROBABILITY


def _measurements(domain: DomainModel, batch: SceneBatch) -> dict[str, NDArray[np.float64]]:
    """Per typical-value property IRI, its value for every object of a non-empty batch (NaN where not measured)."""
    features = tuple(f for f in domain.features if f.kind == "unary" and f.property_iri)
    context = FeatureContext(batch.primitives, batch.scene_of, batch.supports, domain.contact_tolerance)
    values = unary_values(batch, features, context)
    out: dict[str, NDArray[np.float64]] = {}
    for k, f in enumerate(features):
        column = values[:, k]
        if f.property_iri in out:  # a second feature of the same property fills the first's gaps
            column = np.where(np.isfinite(out[f.property_iri]), out[f.property_iri], column)
        out[f.property_iri] = column
    p = batch.primitives  # the box's own sides: its vertical extent and the longer and shorter horizontal ones
    rows = np.arange(batch.n_nodes)
    vertical = np.argmax(np.abs(p.axes[:, 2, :]), axis=1)
    height = 2.0 * radius_along(p, np.broadcast_to(_UP, (batch.n_nodes, 3)))
    horizontal = np.sort(np.where(np.arange(3)[None, :] == vertical[:, None], -np.inf, p.extents), axis=1)
    length, width = horizontal[rows, 2], horizontal[rows, 1]
    boxes = ~p.is_patch
    geometric = {"hasLength": np.where(boxes, length, np.nan), "hasWidth": np.where(boxes, width, np.nan),
                 "hasHeight": np.where(boxes, height, np.nan), "hasCentroidHeight": p.centroid[:, 2].copy()}
    for prop in domain.properties:
        if prop.iri not in out and prop.name in geometric:
            out[prop.iri] = geometric[prop.name]
    return out


def _refine_value(domain: DomainModel, prop: TypicalProperty, old: TypicalValue, data: NDArray[np.float64],
                  prior_weight: float, class_name: str) -> ValueChange:
    log = prop.log_scale and old.mean > 0  # the caller keeps only positive values of a log-scale property
    x = np.log(data) if log else data
    location, spread = robust_location_spread(x)
    if log:
        prior_mean = math.log(old.mean)
        prior_std = old.log_std if old.log_std is not None else math.log1p(old.std / old.mean)
    else:
        prior_mean, prior_std = old.mean, old.std
    if old.samples:  # a value refined before counts as the samples and prior it was pooled from
        weight = old.weight or prior_weight + old.samples
    else:
        weight = conflict_weight(prior_mean, prior_std, prior_weight, location, spread)
    m, s = pool_normal(prior_mean, prior_std, weight, location, spread, len(x))
    lo = prop.minimum if prop.minimum is not None else -math.inf
    hi = prop.maximum if prop.maximum is not None else math.inf
    mean = float(np.clip(math.exp(m) if log else m, lo, hi))
    if log:
        level, fits = _nearest_level(domain.qualitative_values, s, lambda q: math.log1p(prop.std(mean, q.deviation_factor) / mean), old.variability)
        # a qualitative variability means a normal, which is close to the log-normal the data show only while narrow
        fits = fits and prop.std(mean, level.deviation_factor) <= LOG_NORMAL_AS_NORMAL * mean
    else:
        level, fits = _nearest_level(domain.qualitative_values, s, lambda q: prop.std(mean, q.deviation_factor), old.variability)
    exact_std = exact_gsd = None
    if not fits and log:
        exact_gsd = math.exp(s)
    elif not fits:
        exact_std = s
    std = mean * (exact_gsd - 1.0) if exact_gsd is not None else exact_std if exact_std is not None else prop.std(mean, level.deviation_factor)
    # the data's quantiles by the inverse of their distribution function, which counting every object twice leaves
    # as it is (interpolating ones would not), so that refining twice equals refining once with twice the weight
    levels = np.array(QUANTILE_LEVELS)
    data_q = np.quantile(x, levels, method="inverted_cdf")
    pooled = (weight * _prior_quantiles(old, prop, levels, log) + len(x) * data_q) / (weight + len(x))
    values = np.clip(np.exp(pooled) if log else pooled, lo, hi)
    return ValueChange(class_name=class_name, class_iri=old.class_iri, property_iri=old.property_iri, unit=prop.unit,
                       log_scale=log, n=len(x), location=location, spread=spread, old=old, mean=mean, std=std,
                       variability=level.iri, exact_std=exact_std, exact_gsd=exact_gsd, samples=old.samples + len(x),
                       weight=weight + len(x), values=data,
                       quantiles=tuple(zip(QUANTILE_LEVELS, (float(v) for v in values))))


def _prior_quantiles(old: TypicalValue, prop: TypicalProperty, levels: NDArray[np.float64], log: bool) -> NDArray[np.float64]:
    """The quantiles of the distribution synthetic scenes draw ``old`` from, on the log scale with ``log``: what the
    data's quantiles are averaged with."""
    q = value_quantiles(prop, old, levels)
    return np.log(np.maximum(q, 1e-12)) if log else q


def estimate_refinement(domain: DomainModel, batch: SceneBatch, *, prior_weight: float = DEFAULT_PRIOR_WEIGHT) -> Refinement:
    """Re-estimate ``domain``'s typical values, relation probabilities and occurrences from the labelled objects of
    ``batch`` (whose class names are the domain's). Values no labelled object measures stay as they are: a class
    absent from the data keeps every value, an empty batch changes nothing."""
    if prior_weight < 0 or not math.isfinite(prior_weight):
        raise ValueError(f"prior_weight must be a finite number >= 0, got {prior_weight}")
    if batch.n_nodes and tuple(batch.class_names) != domain.class_names:
        raise ValueError(f"the scenes' classes {list(batch.class_names)} are not domain {domain.name}'s")
    classes = domain.recognisable_classes
    labels = batch.labels
    labelled = labels >= 0
    measured = _measurements(domain, batch) if batch.n_nodes else {}
    props = {p.iri: p for p in domain.properties}
    values = []
    for k, c in enumerate(classes):
        mine = labels == k
        if not mine.any():
            continue
        for prop_iri, old in sorted(domain.typical_values_of(c.iri).items()):
            if old.class_iri != c.iri or prop_iri not in measured:
                continue  # inherited values belong to their parent; unmeasured ones stay
            data = measured[prop_iri][mine]
            data = data[np.isfinite(data)]
            if props[prop_iri].log_scale and old.mean > 0:
                data = data[data > 0]
            if len(data):
                values.append(_refine_value(domain, props[prop_iri], old, data, prior_weight, c.name))
    correlations = refine_correlations(domain, measured, labels, prior_weight) if labelled.any() else []
    scene_of = batch.scene_of
    relations = _refine_relations(domain, batch, labels, scene_of, prior_weight) if labelled.any() else []
    occurrences = _refine_occurrences(domain, batch, labels, scene_of, prior_weight) if labelled.any() else []
    affinities = refine_affinities(domain, batch, labels, prior_weight) if labelled.any() else []
    return Refinement(domain=domain, prior_weight=prior_weight, n_scenes=batch.n_scenes, n_objects=int(labelled.sum()),
                      values=tuple(values), relations=tuple(relations), occurrences=tuple(occurrences),
                      correlations=tuple(correlations), affinities=tuple(affinities))


def _members(domain: DomainModel, labels: NDArray[np.int64], class_iri: str) -> NDArray[np.bool_]:
    """Objects whose class is ``class_iri`` or one of its subclasses."""
    inside = np.array([class_iri in domain.ancestors(c.iri) for c in domain.recognisable_classes] + [False])
    return inside[np.where(labels >= 0, labels, len(inside) - 1)]


def _refine_relations(domain: DomainModel, batch: SceneBatch, labels: NDArray[np.int64], scene_of: NDArray[np.int64],
                      prior_weight: float) -> list[RelationChange]:
    out = []
    for r in domain.relations:
        kind = relation_kind(r.property_iri)
        if kind is None:
            continue
        subjects = np.flatnonzero(_members(domain, labels, r.subject_iri))
        targets = np.flatnonzero(_members(domain, labels, r.object_iri))
        if not len(subjects) or not len(targets):
            continue
        # every (subject, target) pair of one scene; a subject counts once, when some target of its scene is there
        same = scene_of[subjects][:, None] == scene_of[targets][None, :]
        same &= subjects[:, None] != targets[None, :]
        si, ti = np.nonzero(same)
        if not len(si):
            continue
        holds = relation_holds(batch, subjects[si], targets[ti], np.full(len(si), kind),
                               context_range=domain.context_range, contact_tolerance=domain.contact_tolerance)
        counted = np.unique(si)
        hits = int(len(np.unique(si[holds])))
        n = int(len(counted))
        weight = (r.weight or prior_weight + r.samples) if r.samples else probability_conflict_weight(r.probability, prior_weight, hits, n)
        p = pool_probability(r.probability, weight, hits, n)
        level, fits = _nearest_probability(domain.qualitative_values, p, r.frequency, "relation")
        out.append(RelationChange(subject_iri=r.subject_iri, property_iri=r.property_iri, object_iri=r.object_iri, n=n,
                                  hits=hits, old_frequency=r.frequency, old_probability=r.probability, probability=p,
                                  frequency=level.iri, exact=None if fits else p, samples=r.samples + n,
                                  weight=weight + n))
    return out


def _refine_occurrences(domain: DomainModel, batch: SceneBatch, labels: NDArray[np.int64], scene_of: NDArray[np.int64],
                        prior_weight: float) -> list[OccurrenceChange]:
    n_scenes = batch.n_scenes
    out = []
    for k, c in enumerate(domain.recognisable_classes):
        counts = np.bincount(scene_of[labels == k], minlength=n_scenes)
        present = int((counts > 0).sum())
        if not present:
            continue  # a class the data never shows may just not have been labelled: it keeps its values
        occurrence_weight = ((c.occurrence_weight or prior_weight + c.occurrence_samples) if c.occurrence_samples
                             else probability_conflict_weight(c.occurrence_probability, prior_weight, present, n_scenes))
        occurrence = pool_probability(c.occurrence_probability, occurrence_weight, present, n_scenes)
        level, fits = _nearest_probability(domain.qualitative_values, occurrence, c.occurrence, "occurrence")
        shown = counts[counts > 0]
        # the generator adds each further instance, up to maxInstances, with the repetition probability
        max_instances = max(c.max_instances, int(np.ceil(np.percentile(shown, 90))))
        extra = int(np.minimum(shown - 1, max_instances - 1).sum())
        trials = present * (max_instances - 1)
        repetition_weight = ((c.repetition_weight or prior_weight + c.repetition_samples) if c.repetition_samples
                             else probability_conflict_weight(c.repetition_probability, prior_weight, extra, trials))
        repetition = pool_probability(c.repetition_probability, repetition_weight, extra, trials)
        rep_level, rep_fits = _nearest_probability(domain.qualitative_values, repetition, None, "occurrence")
        out.append(OccurrenceChange(class_iri=c.iri, n=n_scenes, present=present, extra=extra, old_occurrence=c.occurrence,
                                    old_occurrence_probability=c.occurrence_probability, occurrence_probability=occurrence,
                                    occurrence=level.iri, exact_occurrence=None if fits else occurrence,
                                    old_max_instances=c.max_instances, max_instances=max_instances,
                                    old_repetition_probability=c.repetition_probability, repetition_probability=repetition,
                                    repetition=rep_level.iri, exact_repetition=None if rep_fits else repetition,
                                    occurrence_samples=c.occurrence_samples + n_scenes,
                                    repetition_samples=c.repetition_samples + trials,
                                    occurrence_weight=occurrence_weight + n_scenes,
                                    repetition_weight=repetition_weight + trials))
    return out
