"""The typed, immutable domain model that everything downstream of the knowledge base consumes.

IRIs are plain strings; nothing here imports an RDF library (the model is derived in ``_build.py`` from the rows
of the SPARQL queries in ``kbrec/queries``).
"""

from __future__ import annotations

import difflib
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "local_name",
    "QualitativeValue",
    "TypicalProperty",
    "RelationProperty",
    "Requirement",
    "DefinedClass",
    "TypicalValue",
    "ValueCorrelation",
    "NeighbourAffinity",
    "Relation",
    "ObjectClass",
    "Feature",
    "FeatureSet",
    "DomainModel",
]

FeatureKind = Literal["unary", "pairwise"]
PrimitiveKind = Literal["planarPatch", "orientedBox"]


def local_name(iri: str) -> str:
    """The part of an IRI after its last ``#`` or ``/``: ``...office#TableTop`` -> ``TableTop``."""
    for sep in ("#", "/"):
        if sep in iri:
            iri = iri.rsplit(sep, 1)[1] or iri
    return iri


def lineage(class_iri: str, by_iri: dict[str, ObjectClass]) -> tuple[str, ...]:
    """A class and its ancestors among ``by_iri``, nearest first (breadth-first): whose typical values it inherits."""
    order, frontier = [class_iri], [class_iri]
    while frontier:
        nxt = [p for c in frontier if c in by_iri for p in by_iri[c].parents if p not in order]
        order.extend(dict.fromkeys(nxt))
        frontier = nxt
    return tuple(order)


@dataclass(frozen=True, slots=True)
class QualitativeValue:
    """One of null ... veryHigh with the numbers that sampling uses."""

    iri: str
    name: str
    rank: int
    occurrence_probability: float
    relation_probability: float
    deviation_factor: float


@dataclass(frozen=True, slots=True)
class TypicalProperty:
    """A typical-value property (``kbrec:hasArea`` ...) with its unit, deviation scale and bounds; ``log_scale``: its
    values are positive and scale-free (``kbrec:logScale``)."""

    iri: str
    name: str
    label: str
    unit: str
    deviation_scale: float | None
    minimum: float | None
    maximum: float | None
    log_scale: bool = False

    def std(self, mean: float, deviation_factor: float) -> float:
        """Standard deviation for a typical value: factor x scale, or factor x |mean| without a scale."""
        base = self.deviation_scale if self.deviation_scale is not None else abs(mean)
        return deviation_factor * base


@dataclass(frozen=True, slots=True)
class RelationProperty:
    """A spatial relation property (``kbrec:isOn`` ...) with its inverse, if any."""

    iri: str
    name: str
    label: str
    inverse: str | None
    symmetric: bool


@dataclass(frozen=True, slots=True)
class Requirement:
    """``property some class``, one restriction of a defined class: an object of the class's base needs an object of
    ``class_iri`` that it stands in ``property_iri`` to (and that stands in ``inverse_iri`` to it).

    ``description`` words what an object lacks without it, from the ontology's labels ("a <label> to its <side>")."""

    property_iri: str
    inverse_iri: str
    class_iri: str
    description: str


@dataclass(frozen=True, slots=True)
class DefinedClass:
    """``iri EquivalentTo base and (property some class) and ...``: a class kbrec does not recognise, but which a
    reasoner classifies recognised objects of ``base`` into when every requirement holds; SPARQL and the world model
    can list the objects that miss one (closed world)."""

    iri: str
    name: str
    label: str
    base: str
    requirements: tuple[Requirement, ...]


@dataclass(frozen=True, slots=True)
class TypicalValue:
    """``class SubClassOf property value mean``, annotated with a variability that gives ``std``.

    ``log_std`` is set where the axiom states an exact ``kbrec:geometricStandardDeviation`` (``ln`` of it): the value is
    then log-normal with median ``mean``, and ``std = mean * (gsd - 1)`` keeps the same spread on a log scale. An exact
    ``kbrec:standardDeviation`` sets ``std`` itself. ``samples``: how many labelled objects kbrec refine estimated the
    value from (0 for a knowledge-elicited one); ``weight``: how many samples it counts as in the next refinement.
    ``quantiles``: (probability, value) pairs of the value's distribution where kbrec refine wrote them
    (``kbrec:quantiles``); synthetic scenes then draw from them instead of from mean and deviation."""

    class_iri: str
    property_iri: str
    mean: float
    variability: str
    std: float
    log_std: float | None = None
    samples: int = 0
    weight: float = 0.0
    quantiles: tuple[tuple[float, float], ...] | None = None

    @property
    def property_name(self) -> str:
        return local_name(self.property_iri)


@dataclass(frozen=True, slots=True)
class ValueCorrelation:
    """``class kbrec:valueCorrelation "first second coefficient"``: two typical values of a class that vary together
    (the Gaussian copula's correlation of the two, on the log scale for log-scale properties). ``samples``: how many
    labelled objects kbrec refine estimated it from; ``weight`` how many it counts as in the next refinement."""

    class_iri: str
    first_iri: str
    second_iri: str
    coefficient: float
    samples: int = 0
    weight: float = 0.0


@dataclass(frozen=True, slots=True)
class NeighbourAffinity:
    """``first kbrec:neighbourAffinity "second affinity"``: how much more often than chance objects of two classes
    are neighbours in a scene, as a log ratio (0: chance), the same either way round. ``samples``: how many edges
    between the two kbrec refine observed; ``weight``: how many expected edges it counts as in the next
    refinement (0 for one stated by hand)."""

    first_iri: str
    second_iri: str
    affinity: float
    samples: int = 0
    weight: float = 0.0


@dataclass(frozen=True, slots=True)
class Relation:
    """``subject SubClassOf property some object``, annotated with how often it holds; ``samples``: how many labelled
    objects kbrec refine estimated ``probability`` from (0 for a knowledge-elicited one), ``weight`` how many it counts
    as in the next refinement."""

    subject_iri: str
    property_iri: str
    object_iri: str
    frequency: str
    probability: float
    samples: int = 0
    weight: float = 0.0

    @property
    def property_name(self) -> str:
        return local_name(self.property_iri)


@dataclass(frozen=True, slots=True)
class ObjectClass:
    """A class of the domain's hierarchy; the recognisable ones are its leaves."""

    iri: str
    name: str
    label: str
    parents: tuple[str, ...]
    comment: str = ""
    recognisable: bool = False
    occurrence: str | None = None
    occurrence_probability: float = 0.0
    max_instances: int = 1
    repetition_probability: float = 0.0
    shape_model: str = "boxShape"
    occurrence_samples: int = 0
    repetition_samples: int = 0
    occurrence_weight: float = 0.0
    repetition_weight: float = 0.0
    small: bool = False


@dataclass(frozen=True, slots=True)
class Feature:
    """A unary or pairwise feature: computed by kbrec (``computation``) or measured by perception.

    ``property_iri`` is the typical-value property it measures (``kbrec:correspondsToProperty``), whose class values
    shape the recogniser's unary potentials; ``log_scale`` says its values are positive and scale-free, compared as
    logarithms (``kbrec:logScale`` on its computation or property); ``factors`` are the typical-value properties its
    computation multiplies (power +1) or divides by (-1), from which a class's typical value of it derives."""

    iri: str
    name: str
    kind: FeatureKind
    notation: str
    label: str
    computation: str | None
    measured: bool
    property_iri: str | None
    unit: str
    log_scale: bool = False
    factors: tuple[tuple[str, int], ...] = ()


@dataclass(frozen=True, slots=True)
class FeatureSet:
    """A named selection of features (e.g. configuration #2); ``features`` are IRIs, unary first, by notation."""

    iri: str
    notation: str
    label: str
    features: tuple[str, ...]

    @property
    def name(self) -> str:
        return local_name(self.iri)


@dataclass(frozen=True, slots=True)
class DomainModel:
    """Everything kbrec knows about one domain, as read from its ontology through SPARQL.

    Attributes
    ----------
    classes : tuple of ObjectClass
        The domain's class hierarchy under its root class; ``recognisable_classes`` are its leaves.
    typical_values, relations : tuples
        The annotated SubClassOf axioms, as declared (see ``typical_values_of`` for inherited values).
    features, feature_sets : tuples
        Feature individuals and the sets that list them; ``default_feature_set`` is an IRI.
    qualitative_values : tuple of QualitativeValue
        The table null ... veryHigh with occurrence and relation probabilities and deviation factors.
    context_range, scene_extent, contact_tolerance : float
        Metres: largest gap for a scene-graph edge; side of the region synthetic scenes scatter free objects over
        (None for domains on a support); largest gap at which primitives touch (default 0.02 m).
    context_neighbours : int
        Most scene-graph neighbours per object (the nearest within the context range; default 24), so that dense
        scenes cost linearly in their objects.
    relation_properties : tuple of RelationProperty
        The spatial relation properties, with their inverses.
    segmentation_scale : tuple of (str, float) pairs
        What the domain says of the scale its clouds are segmented at (``kbrec:voxelSize``, ``kbrec:planeDistance``,
        ``kbrec:clusterDistance``), as segmentation parameters (``voxel_size``, ``ransac_distance``,
        ``cluster_eps``); what it does not say comes from the defaults of its segmentation mode.
    split_concave_parts : bool
        ``kbrec:splitConcaveParts``: the objects mode splits clusters at concave creases (``split_concave``).
    correlations : tuple of ValueCorrelation
        Pairs of a class's typical values that vary together (``kbrec:valueCorrelation``, written by kbrec refine);
        synthetic scenes draw them jointly.
    affinities : tuple of NeighbourAffinity
        Pairs of classes that are neighbours more or less often than chance (``kbrec:neighbourAffinity``, written
        by kbrec refine); a CRF trained with ``cooccurrence='stated'`` takes them as its co-occurrence bias
        (``affinity_matrix``).
    defined_classes : tuple of DefinedClass
        The classes the ontology defines (``owl:equivalentClass``) as a base class with required neighbours: rules
        over recognised objects, which kbrec never recognises itself.
    """

    iri: str
    label: str
    source: str
    ontology_iri: str | None
    version_iri: str | None
    version_info: str | None
    primitive_kind: PrimitiveKind
    context_range: float
    context_neighbours: int
    scene_extent: float | None
    contact_tolerance: float
    root_class: str
    support_class: ObjectClass | None
    default_feature_set: str
    classes: tuple[ObjectClass, ...]
    typical_values: tuple[TypicalValue, ...]
    relations: tuple[Relation, ...]
    features: tuple[Feature, ...]
    feature_sets: tuple[FeatureSet, ...]
    qualitative_values: tuple[QualitativeValue, ...]
    properties: tuple[TypicalProperty, ...]
    relation_properties: tuple[RelationProperty, ...] = field(default=())
    defined_classes: tuple[DefinedClass, ...] = field(default=())
    segmentation_scale: tuple[tuple[str, float], ...] = field(default=())
    split_concave_parts: bool = False
    correlations: tuple[ValueCorrelation, ...] = field(default=())
    affinities: tuple[NeighbourAffinity, ...] = field(default=())

    @property
    def name(self) -> str:
        """Short name of the domain: the ontology's last IRI segment (``office``)."""
        return local_name(self.ontology_iri or self.iri)

    @property
    def max_object_size(self) -> float | None:
        """Metres: the largest ``kbrec:maximumValue`` of the typical properties measured in metres (the largest
        plausible side of an object), or None when none is bounded."""
        bounds = [p.maximum for p in self.properties if p.unit == "m" and p.maximum is not None]
        return max(bounds) if bounds else None

    @property
    def recognisable_classes(self) -> tuple[ObjectClass, ...]:
        """The classes a recogniser chooses between, in a fixed order (by name)."""
        return tuple(sorted((c for c in self.classes if c.recognisable), key=lambda c: c.name))

    @property
    def class_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.recognisable_classes)

    @property
    def measured_quantities(self) -> dict[str, str]:
        """The measured features as feature name -> measured quantity (the property's local name, such as
        ``hasPlanarity``): what :func:`kbrec.perception.segment` computes per segment."""
        return {f.name: local_name(f.property_iri) for f in self.features if f.measured and f.property_iri}

    @property
    def small_class_names(self) -> tuple[str, ...]:
        """The recognised classes that are small objects (``kbrec:smallObject`` on them or an ancestor)."""
        by_iri = {c.iri: c for c in self.classes}
        return tuple(c.name for c in self.recognisable_classes
                     if any(by_iri[a].small for a in self.ancestors(c.iri) if a in by_iri))

    def resolve_class(self, name_or_iri: str) -> ObjectClass:
        """The class with this local name, label or IRI (the support class included).

        Raises ``KeyError`` naming the closest known names.
        """
        every = self.classes + ((self.support_class,) if self.support_class else ())
        for c in every:
            if name_or_iri in (c.iri, c.name, c.label):
                return c
        close = difflib.get_close_matches(name_or_iri, [c.name for c in every], n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else f"; known: {', '.join(c.name for c in every)}"
        raise KeyError(f"No class {name_or_iri!r} in domain {self.name}{hint}")

    def feature(self, name_or_iri: str) -> Feature:
        """The feature with this feature name, notation or IRI."""
        for f in self.features:
            if name_or_iri in (f.iri, f.name, f.notation, local_name(f.iri)):
                return f
        raise KeyError(f"No feature {name_or_iri!r} in domain {self.name}; known: {', '.join(f.name for f in self.features)}")

    def feature_set(self, key: str | None = None) -> FeatureSet:
        """The feature set with this notation (``#2``), local name, label or IRI; the default one for ``None``."""
        key = self.default_feature_set if key is None else key
        for s in self.feature_sets:
            if key in (s.iri, s.name, s.notation, s.label):
                return s
        known = ", ".join(f"{s.notation} ({s.name})" for s in self.feature_sets)
        raise KeyError(f"No feature set {key!r} in domain {self.name}; known: {known}")

    def ancestors(self, class_iri: str) -> tuple[str, ...]:
        """The class and its named ancestors inside the domain, nearest first (breadth-first)."""
        by_iri = {c.iri: c for c in self.classes}
        if self.support_class:
            by_iri[self.support_class.iri] = self.support_class
        return lineage(class_iri, by_iri)

    def typical_values_of(self, class_iri: str) -> dict[str, TypicalValue]:
        """Typical values per property IRI for a class, inheriting those its ancestors declare."""
        own: dict[str, dict[str, TypicalValue]] = {}
        for tv in self.typical_values:
            own.setdefault(tv.class_iri, {})[tv.property_iri] = tv
        result: dict[str, TypicalValue] = {}
        for iri in reversed(self.ancestors(class_iri)):
            result.update(own.get(iri, {}))
        return result

    def correlations_of(self, class_iri: str) -> dict[tuple[str, str], ValueCorrelation]:
        """The value correlations stated on a class, per (first, second) property IRI in sorted order."""
        return {tuple(sorted((c.first_iri, c.second_iri))): c for c in self.correlations  # type: ignore[misc]
                if c.class_iri == class_iri}

    def affinity_matrix(self) -> NDArray[np.float64]:
        """The stated neighbour affinities of the recognisable classes, shape (n_classes, n_classes) in
        ``class_names`` order, symmetric; 0 (chance) for a pair the ontology does not state."""
        index = {c.iri: k for k, c in enumerate(self.recognisable_classes)}
        out = np.zeros((len(index), len(index)))
        for a in self.affinities:
            i, j = index.get(a.first_iri), index.get(a.second_iri)
            if i is not None and j is not None:
                out[i, j] = out[j, i] = a.affinity
        return out

    def affinity_of(self, first_iri: str, second_iri: str) -> NeighbourAffinity | None:
        """The stated affinity of two classes, either way round, or None."""
        return next((a for a in self.affinities if {a.first_iri, a.second_iri} == {first_iri, second_iri}), None)

    def qualitative_value(self, iri_or_name: str) -> QualitativeValue:
        for q in self.qualitative_values:
            if iri_or_name in (q.iri, q.name):
                return q
        raise KeyError(f"No qualitative value {iri_or_name!r}; known: {', '.join(q.name for q in self.qualitative_values)}")

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dictionary of the whole model."""
        data = asdict(self)
        data["name"] = self.name
        data["recognisable_classes"] = list(self.class_names)
        return data
