"""Which classes stand next to which in labelled scenes: each pair's neighbour affinity (the log ratio of its
observed to its expected context edges, ``kbrec.features.pooled_affinity``), pooled with what the ontology states
(``kbrec:neighbourAffinity``; chance where it states nothing), for a CRF that takes its co-occurrence bias from the
knowledge base (``cooccurrence='stated'``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kbrec.domain import DomainModel
from kbrec.features import UNSTATED_WEIGHT, expected_counts, neighbour_counts, pooled_affinity, scene_edges
from kbrec.scenes import SceneBatch

__all__ = ["AffinityChange", "refine_affinities", "AFFINITY_WRITTEN"]

AFFINITY_WRITTEN = 0.1
"""A pooled affinity is written only from this far from chance on (a ratio of 0.9 or 1.1), or where the ontology
already states one: nearer pairs barely change a score and would bury a reviewer in annotations."""


@dataclass(frozen=True, kw_only=True)
class AffinityChange:
    """Two classes' neighbour affinity: ``observed`` context edges joined them where ``expected`` would by chance;
    pooled with the ontology's ``old`` log ratio (0 where it states none), which counted as ``prior_weight``
    expected edges. ``samples``: edges observed so far; ``weight``: expected edges it counts as next time."""

    first_name: str
    first_iri: str
    second_name: str
    second_iri: str
    observed: float
    expected: float
    old: float | None
    prior_weight: float
    affinity: float
    samples: int
    weight: float

    @property
    def ratio(self) -> float:
        """How many times as often as chance the two classes are neighbours."""
        return math.exp(self.affinity)


def refine_affinities(domain: DomainModel, batch: SceneBatch, labels: NDArray[np.int64],
                      prior_weight: float) -> list[AffinityChange]:
    """Every pair of recognisable classes the data show (some edge joins them, or chance says one would), pooled
    with the ontology's statement: one stated by hand counts as ``prior_weight`` expected edges, one refined
    before as the expected edges it was pooled from (kbrec:weight), an unstated one as chance worth
    :data:`~kbrec.features.UNSTATED_WEIGHT` expected edges. Written where at least :data:`AFFINITY_WRITTEN` from
    chance or already stated.

    The rule: refining twice on the same scenes equals refining once on them counted twice (counts add). On two
    different sets of scenes it holds only roughly: the expected edges are shared out by each set's own class
    mix, and a pair left unwritten (near chance) starts afresh next time."""
    classes = domain.recognisable_classes
    k = len(classes)
    observed = neighbour_counts(scene_edges(domain, batch), labels, k)
    expected = expected_counts(observed)
    out = []
    for i in range(k):
        for j in range(i, k):
            n, e = float(observed[i, j]), float(expected[i, j])
            if n == 0 and e == 0:
                continue  # a class absent from the data, or never at an edge: the ontology's statement stands
            stated = domain.affinity_of(classes[i].iri, classes[j].iri)
            if stated is None:
                old, w = 0.0, UNSTATED_WEIGHT
            else:
                # refined before: the expected edges it was pooled from (kbrec:weight); stated by hand: the prior
                # weight, and at least what an unstated pair counts as (a weight of 0 and no edge: log 0)
                old, w = stated.affinity, stated.weight or max(prior_weight, UNSTATED_WEIGHT)
            pooled = float(pooled_affinity(np.array(n), np.array(e), np.array(old), np.array(w)))
            if abs(pooled) < AFFINITY_WRITTEN and stated is None:
                continue
            out.append(AffinityChange(first_name=classes[i].name, first_iri=classes[i].iri,
                                      second_name=classes[j].name, second_iri=classes[j].iri, observed=n, expected=e,
                                      old=None if stated is None else stated.affinity, prior_weight=w, affinity=pooled,
                                      samples=(stated.samples if stated is not None else 0) + int(round(n)),
                                      weight=w + e))
    return out
