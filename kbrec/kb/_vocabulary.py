"""kbrec's own vocabulary as a closed namespace, and the prefix policies used when serialising.

The term list mirrors ``ontologies/core.owl``; ``tests/kb/test_vocabulary.py`` fails when they drift apart.
"""

from __future__ import annotations

from rdflib import Graph, Namespace, URIRef
from rdflib.namespace import DCTERMS, OWL, PROV, RDF, RDFS, SKOS, SOSA, XSD, DefinedNamespace

from kbrec._resources import SHIPPED_DOMAINS

__all__ = ["KBREC", "ONTOLOGY_BASE", "bind_prefixes", "PREFIX_POLICIES"]

ONTOLOGY_BASE = "https://w3id.org/kbrec/ontologies/"


class KBREC(DefinedNamespace):
    """Terms of the kbrec core ontology; an unknown term raises ``AttributeError``."""

    _NS = Namespace(ONTOLOGY_BASE + "core#")
    _fail = True

    # classes
    QualitativeValue: URIRef
    Feature: URIRef
    UnaryFeature: URIRef
    PairwiseFeature: URIRef
    FeatureSet: URIRef
    Computation: URIRef
    UnaryComputation: URIRef
    PairwiseComputation: URIRef
    Domain: URIRef
    PrimitiveKind: URIRef
    PhysicalObject: URIRef
    Anchor: URIRef
    UnknownObject: URIRef
    Observation: URIRef
    Scene: URIRef
    Robot: URIRef
    ClassProbability: URIRef
    ShapeModel: URIRef
    # annotation properties
    variability: URIRef
    frequency: URIRef
    frequencyOfOccurrence: URIRef
    maxInstances: URIRef
    ofClass: URIRef
    hasShapeModel: URIRef
    frequencyOfRepetition: URIRef
    unit: URIRef
    deviationScale: URIRef
    minimumValue: URIRef
    maximumValue: URIRef
    logScale: URIRef
    multiplies: URIRef
    divides: URIRef
    rootClass: URIRef
    supportClass: URIRef
    correspondsToProperty: URIRef
    smallObject: URIRef
    # annotation properties kbrec refine writes
    standardDeviation: URIRef
    geometricStandardDeviation: URIRef
    valueCorrelation: URIRef
    neighbourAffinity: URIRef
    quantiles: URIRef
    probabilityOfRelation: URIRef
    probabilityOfOccurrence: URIRef
    probabilityOfRepetition: URIRef
    sampleCount: URIRef
    weight: URIRef
    previousValue: URIRef
    refinementPriorWeight: URIRef
    # object properties
    computedBy: URIRef
    hasClassProbability: URIRef
    includesFeature: URIRef
    primitiveKind: URIRef
    defaultFeatureSet: URIRef
    spatialRelation: URIRef
    isNearTo: URIRef
    isOn: URIRef
    isUnder: URIRef
    isLeftOf: URIRef
    isRightOf: URIRef
    isBehind: URIRef
    isInFrontOf: URIRef
    observedIn: URIRef
    madeByRobot: URIRef
    # data properties
    occurrenceProbability: URIRef
    relationProbability: URIRef
    deviationFactor: URIRef
    rank: URIRef
    featureName: URIRef
    isMeasured: URIRef
    contextRange: URIRef
    contextNeighbours: URIRef
    sceneExtent: URIRef
    contactTolerance: URIRef
    voxelSize: URIRef
    planeDistance: URIRef
    clusterDistance: URIRef
    splitConcaveParts: URIRef
    hasTypicalValue: URIRef
    hasArea: URIRef
    hasCentroidHeight: URIRef
    hasElongation: URIRef
    hasOrientation: URIRef
    hasBiggestArea: URIRef
    hasSize: URIRef
    hasColorVariation: URIRef
    hasPlanarity: URIRef
    hasLength: URIRef
    hasWidth: URIRef
    hasHeight: URIRef
    hasDistanceFromSupportBorder: URIRef
    firstSeen: URIRef
    centroidX: URIRef
    centroidY: URIRef
    centroidZ: URIRef
    boxLength: URIRef
    boxWidth: URIRef
    boxHeight: URIRef
    boxYaw: URIRef
    recognitionProbability: URIRef
    observationCount: URIRef
    probability: URIRef
    atypicality: URIRef
    lastSeen: URIRef
    # individuals: qualitative values, primitive kinds, computations
    null: URIRef
    veryLow: URIRef
    low: URIRef
    medium: URIRef
    high: URIRef
    veryHigh: URIRef
    planarPatch: URIRef
    orientedBox: URIRef
    boxShape: URIRef
    cylinderShape: URIRef
    bowlShape: URIRef
    mugShape: URIRef
    cutleryShape: URIRef
    centroidHeight: URIRef
    orientation: URIRef
    boundingBoxArea: URIRef
    elongation: URIRef
    volume: URIRef
    biggestArea: URIRef
    horizontalArea: URIRef
    verticalArea: URIRef
    horizontalElongation: URIRef
    verticalElongation: URIRef
    distanceFromSupportCentre: URIRef
    distanceFromSupportBorder: URIRef
    perpendicularity: URIRef
    onUnder: URIRef
    verticalCentroidDistance: URIRef
    areaRatio: URIRef
    elongationRatio: URIRef
    principalDirectionDifference: URIRef
    volumeRatio: URIRef
    connectivity: URIRef
    horizontalCentroidDistance: URIRef
    supportCentreDistanceDifference: URIRef
    supportBorderDistanceDifference: URIRef
    angleFromSupportCentre: URIRef
    lateralOffset: URIRef
    frontalOffset: URIRef


_CORE_PREFIXES = {
    "rdf": RDF._NS, "rdfs": RDFS._NS, "owl": OWL._NS, "xsd": XSD._NS,
    "skos": SKOS._NS, "dcterms": DCTERMS._NS, "kbrec": KBREC._NS,
}
PREFIX_POLICIES: dict[str, dict[str, Namespace]] = {
    "core": _CORE_PREFIXES,
    "domains": {
        **_CORE_PREFIXES,
        "sosa": SOSA._NS, "prov": PROV._NS,
        **{name: Namespace(f"{ONTOLOGY_BASE}{name}#") for name in SHIPPED_DOMAINS},
    },
}


def bind_prefixes(graph: Graph, policy: str = "core") -> Graph:
    """Bind the prefixes of a named policy (``core`` or ``domains``) on ``graph`` and return it."""
    if policy not in PREFIX_POLICIES:
        raise ValueError(f"prefix policy not supported: {policy!r}; available: {', '.join(sorted(PREFIX_POLICIES))}")
    for prefix, namespace in PREFIX_POLICIES[policy].items():
        graph.bind(prefix, namespace, override=True, replace=True)
    return graph
