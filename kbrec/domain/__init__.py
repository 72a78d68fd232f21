"""The typed, immutable domain model derived from an ontology: classes, typical values, relations, features."""

from kbrec.domain._build import build_domain_model, load_domain
from kbrec.domain._describe import describe
from kbrec.domain._model import (
    DefinedClass,
    DomainModel,
    Feature,
    FeatureSet,
    NeighbourAffinity,
    ObjectClass,
    QualitativeValue,
    Relation,
    RelationProperty,
    Requirement,
    TypicalProperty,
    TypicalValue,
    ValueCorrelation,
    local_name,
)

__all__ = [
    "DefinedClass",
    "DomainModel",
    "Feature",
    "FeatureSet",
    "NeighbourAffinity",
    "ObjectClass",
    "QualitativeValue",
    "Relation",
    "RelationProperty",
    "Requirement",
    "TypicalProperty",
    "TypicalValue",
    "ValueCorrelation",
    "build_domain_model",
    "describe",
    "load_domain",
    "local_name",
]
