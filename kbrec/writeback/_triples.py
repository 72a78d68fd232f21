"""Anchors as RDF: one OWL individual per anchor, typed with its recognised class, with its class distribution,
fused geometry, spatial relations, provenance and observation times. No blank nodes: every node has an IRI."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from functools import lru_cache

import numpy as np
from pyoxigraph import Literal, NamedNode

from kbrec.anchoring import Anchor, anchors_to_batch
from kbrec.domain import DomainModel
from kbrec.kb import KBREC
from kbrec.features import context_edges
from kbrec.geometry import Supports, border_distance, bottom
from kbrec.scenes import SceneBatch
from kbrec.synth import RELATION_KINDS, directed_relations

__all__ = ["WORLD_BASE", "WriteContext", "anchor_iri", "anchor_ntriples", "RELATION_PROPERTIES", "support_iri"]

WORLD_BASE = "https://w3id.org/kbrec/world/"
_K = str(KBREC)
_XSD = "http://www.w3.org/2001/XMLSchema#"
_PROV = "http://www.w3.org/ns/prov#"
RELATION_PROPERTIES = {kind: prop for prop, kind in RELATION_KINDS.items()}
"""Spatial relations written between anchors (kind -> core object property), the synthesis's own list inverted."""


@dataclass(frozen=True)
class WriteContext:
    """Where and on whose behalf anchors are written.

    Attributes
    ----------
    world : str
        Name of the shared world (a restaurant); part of every IRI.
    robot : str
        The robot that observed; its anchors live in the named graph ``<world>/graph/<robot>``.
    model : str
        Which recogniser produced the classes (a file name or version), recorded as provenance.
    epoch : datetime
        Wall-clock time of timestamp 0 (anchor times are seconds since it).
    """

    world: str = "default"
    robot: str = "robot"
    model: str = "kbrec"
    epoch: datetime = datetime(2026, 1, 1, tzinfo=timezone.utc)

    def __post_init__(self) -> None:
        for name in ("world", "robot"):
            value = getattr(self, name)
            if not value or any(c in value for c in "<>\"{}|^`\\ /#?") or not value.isprintable():
                raise ValueError(f"{name} {value!r} cannot be part of an IRI; use letters, digits, '-', '_' or '.'")

    @property
    def prefix(self) -> str:
        return f"{WORLD_BASE}{self.world}/"

    @property
    def graph(self) -> NamedNode:
        return NamedNode(f"{self.prefix}graph/{self.robot}")

    @property
    def inferred_graph(self) -> NamedNode:
        """Where a reasoner's entailments about the robot's world go (``write_inferences``); a write of the world
        drops them, so they are never stale."""
        return NamedNode(f"{self.prefix}graph/{self.robot}/inferred")

    @property
    def robot_iri(self) -> NamedNode:
        return NamedNode(f"{self.prefix}robot/{self.robot}")


def _iri(iri: str, what: str) -> str:
    """``<iri>`` for N-Triples and SPARQL, validated by pyoxigraph: an ontology's IRI can never become statements."""
    try:
        return str(NamedNode(iri))
    except ValueError as exc:
        raise ValueError(f"the {what} has the IRI {iri!r}, which is not a valid IRI ({exc}); fix it in the ontology") from None


def anchor_iri(context: WriteContext, anchor_id: str) -> NamedNode:
    """The stable IRI of an anchor of ``context.robot``."""
    return NamedNode(f"{context.prefix}{context.robot}/{anchor_id}")


@lru_cache(maxsize=4096)  # the anchors of one frame share its timestamp
def _time(context: WriteContext, seconds: float) -> str:
    when = context.epoch + timedelta(seconds=float(seconds))
    return f'"{when.isoformat().replace("+00:00", "Z")}"^^<{_XSD}dateTime>'


def support_iri(context: WriteContext) -> NamedNode:
    """The IRI of the support surface ``context.robot``'s world fused (anchor ids hold no '/', so none collides)."""
    return NamedNode(f"{context.prefix}{context.robot}/support/0")


def _on_support(batch: SceneBatch, domain: DomainModel) -> np.ndarray:
    """Indices of the anchors that stand on the batch's support: centre over its polygon, bottom at its height
    within twice the contact tolerance (a perceived box starts a few mm above the plane segmentation took away)."""
    sup = batch.supports
    if not sup.present[0] or not batch.n_nodes:
        return np.zeros(0, int)
    poly = sup.vertices(0)
    xy = batch.primitives.centroid[:, :2]
    inside = border_distance(xy, np.broadcast_to(poly, (len(xy), *poly.shape))) >= 0
    rests = np.abs(bottom(batch.primitives) - sup.centre[0, 2]) <= 2 * domain.contact_tolerance
    return np.flatnonzero(inside & rests)


def _relations(batch: SceneBatch, domain: DomainModel) -> tuple[np.ndarray, ...]:
    """Subject indices, target indices and property names of every spatial relation the anchors' geometry
    satisfies; "near" once per pair (it is symmetric), the directed relations both ways."""
    none = (np.zeros(0, int), np.zeros(0, int), np.zeros(0, str))
    if batch.n_nodes < 2:
        return none
    pairs = context_edges(batch.node_ptr, batch.primitives, domain.context_range,  # each pair is near
                          max_neighbours=domain.context_neighbours)
    if not len(pairs):
        return none
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    holds = directed_relations(batch, i, j, contact_tolerance=domain.contact_tolerance)
    kinds = [k for k in RELATION_PROPERTIES if k != "near"]
    return (np.concatenate([pairs[:, 0], *(i[holds[k]] for k in kinds)]),
            np.concatenate([pairs[:, 1], *(j[holds[k]] for k in kinds)]),
            np.concatenate([np.full(len(pairs), "near"), *(np.full(holds[k].sum(), k) for k in kinds)]))


def anchor_ntriples(anchors: Sequence[Anchor], domain: DomainModel, context: WriteContext, *, support: object = None,
                    min_probability: float = 0.01) -> list[str]:
    """N-Triples lines that describe ``anchors`` (relations among them included), for ``context.graph``. When the
    domain has a support class and ``support`` is given, the support is an individual too (``support_iri``), and
    the anchors standing on it are ``kbrec:isOn`` it.

    The class distribution is written as one ``kbrec:ClassProbability`` node per class with a probability of at
    least ``min_probability`` (the recognised class always); classes below it are taken as 0.
    """
    cls = {c.name: _iri(c.iri, f"class {c.name} of the domain {domain.name}") for c in domain.classes}
    robot = f"<{context.robot_iri.value}>"
    activity = f"<{context.prefix}recognition/{context.robot}>"
    t, dbl = "<http://www.w3.org/1999/02/22-rdf-syntax-ns#type>", "^^<http://www.w3.org/2001/XMLSchema#double>"
    k = f"<{_K}"
    lines = [f"{robot} {t} {k}Robot> .", f"{activity} {t} <{_PROV}Activity> .",
             f"{activity} <{_PROV}wasAssociatedWith> {robot} .",
             f"{activity} <http://www.w3.org/2000/01/rdf-schema#comment> {Literal(f'recognised by {context.model}')} ."]
    nodes = [f"<{context.prefix}{context.robot}/{a.id}>" for a in anchors]
    for a, s in zip(anchors, nodes):
        if a.class_name not in cls:
            raise ValueError(f"anchor {a.id}: class {a.class_name!r} is not a class of the domain {domain.name}")
        yaw = math.atan2(a.axes[1][0], a.axes[0][0])
        e0, e1, e2 = (float(x) for x in a.extents)
        lines += [
            f"{s} {t} {k}Anchor> .", f"{s} {t} {k}UnknownObject> ." if a.unknown else f"{s} {t} {cls[a.class_name]} .",
            f"{s} {t} <http://www.w3.org/2002/07/owl#NamedIndividual> .",  # OWL 2 DL declaration: owlready2/HermiT need it
            f'{s} {k}recognitionProbability> "{float(a.probability)!r}"{dbl} .',
            f'{s} {k}centroidX> "{float(a.centroid[0])!r}"{dbl} .', f'{s} {k}centroidY> "{float(a.centroid[1])!r}"{dbl} .',
            f'{s} {k}centroidZ> "{float(a.centroid[2])!r}"{dbl} .',
            f'{s} {k}boxLength> "{max(e0, e1)!r}"{dbl} .', f'{s} {k}boxWidth> "{min(e0, e1)!r}"{dbl} .',
            f'{s} {k}boxHeight> "{e2!r}"{dbl} .', f'{s} {k}boxYaw> "{yaw!r}"{dbl} .',
            f'{s} {k}observationCount> "{int(a.observations)}"^^<http://www.w3.org/2001/XMLSchema#integer> .',
            f"{s} {k}firstSeen> {_time(context, a.first_seen)} .", f"{s} {k}lastSeen> {_time(context, a.last_seen)} .",
            f"{s} <{_PROV}wasAttributedTo> {robot} .", f"{s} <{_PROV}wasGeneratedBy> {activity} .",
        ]
        for name, p in a.distribution.items():
            if p >= min_probability or name == a.class_name:
                node = f"<{s[1:-1]}/p/{name}>"
                lines += [f"{s} {k}hasClassProbability> {node} .", f"{node} {k}ofClass> {cls[name]} .",
                          f'{node} {k}probability> "{float(p)!r}"{dbl} .']
                if a.atypicality and name in a.atypicality:
                    lines.append(f'{node} {k}atypicality> "{float(a.atypicality[name])!r}"{dbl} .')
    batch = anchors_to_batch(list(anchors), domain.class_names, support if support is not None else Supports.none(1))
    i, j, kinds = _relations(batch, domain)
    prop = {kind: f"{k}{name}>" for kind, name in RELATION_PROPERTIES.items()}
    lines += [f"{nodes[a]} {prop[kind]} {nodes[b]} ." for a, b, kind in zip(i.tolist(), j.tolist(), kinds.tolist())]
    if domain.support_class is not None and batch.supports.present[0]:
        s = f"<{support_iri(context).value}>"
        cx, cy, h = (float(v) for v in batch.supports.centre[0])
        lines += [f"{s} {t} {_iri(domain.support_class.iri, f'support class of the domain {domain.name}')} .", f"{s} {t} <http://www.w3.org/2002/07/owl#NamedIndividual> .",
                  f'{s} {k}centroidX> "{cx!r}"{dbl} .', f'{s} {k}centroidY> "{cy!r}"{dbl} .',
                  f'{s} {k}centroidZ> "{h!r}"{dbl} .', f"{s} <{_PROV}wasAttributedTo> {robot} ."]
        lines += [f"{nodes[a]} {k}isOn> {s} ." for a in _on_support(batch, domain).tolist()]
    return lines
