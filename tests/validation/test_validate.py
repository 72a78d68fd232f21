"""``kbrec.validate``: shapes, reasoner and domain model, with problems in a person's words."""

from __future__ import annotations

import pytest

from kbrec import validate
from kbrec.validation import validate_with_shapes
from kbrec.kb import load_ontology

from ..conftest import requires_java
from ..kb.test_reasoning import INCONSISTENT

K = "https://w3id.org/kbrec/ontologies/core#"


@pytest.mark.parametrize("name", ["office", "home", "tabletop", "core"])
def test_shipped_ontologies_validate_clean_under_shapes(name: str) -> None:
    from kbrec._resources import ontologies_dir

    assert validate_with_shapes(load_ontology(ontologies_dir() / f"{name}.owl")) == []


@requires_java
def test_shipped_domain_validates_fully(mutated) -> None:
    report = validate("tabletop")
    assert report.conforms and report.checks == ("shapes", "HermiT", "domain model")
    assert report.domain is not None and len(report.domain.class_names) == 9


def test_unknown_qualitative_value_is_named_with_file_and_class(mutated) -> None:
    path = mutated("office", (f'<kbrec:frequencyOfOccurrence rdf:resource="{K}veryHigh"/>',
                              f'<kbrec:frequencyOfOccurrence rdf:resource="{K}sometimes"/>'))
    report = validate(path, reasoner="none")
    assert not report.conforms
    (problem,) = report.problems
    assert problem.file == "office.owl" and problem.subject == "TableTop (table top)"
    assert "qualitative values" in problem.message and "'sometimes'" in problem.message


def test_missing_frequency_and_variability(mutated) -> None:
    path = mutated("office", (f'        <kbrec:frequencyOfOccurrence rdf:resource="{K}low"/>\n', ""),
                   (f'<kbrec:variability rdf:resource="{K}high"/>', ""))
    report = validate(path, reasoner="none")
    messages = [str(p) for p in report.problems]
    assert any(m.startswith("office.owl: TableSide") and "has no kbrec:frequencyOfOccurrence" in m and "Protégé" in m for m in messages)
    assert any(m.startswith("office.owl: Floor") and "hasArea = 4" in m and "no kbrec:variability" in m and "@ button" in m for m in messages)


def test_non_numeric_typical_value(mutated) -> None:
    path = mutated("office", ('>0.74</owl:hasValue>', '>tall</owl:hasValue>'), count=0)
    report = validate(path, reasoner="owlrl")
    assert any(p.subject.startswith("TableTop") and "hasCentroidHeight = tall is not a number" in p.message for p in report.problems)


def test_unknown_relation_frequency(mutated) -> None:
    path = mutated("office", (f'<kbrec:frequency rdf:resource="{K}veryHigh"/>', f'<kbrec:frequency rdf:resource="{K}usually"/>'))
    report = validate(path, reasoner="none")
    assert any("relation" in p.message and "'usually'" in p.message.replace("usually", "'usually'") for p in report.problems)


def test_feature_set_with_unknown_feature(mutated) -> None:
    path = mutated("office", ('<kbrec:includesFeature rdf:resource="https://w3id.org/kbrec/ontologies/office#i5ElongationRatio"/>',
                              '<kbrec:includesFeature rdf:resource="https://w3id.org/kbrec/ontologies/office#i9Colour"/>'))
    report = validate(path, reasoner="none")
    assert any(p.subject.startswith("featureSet4") and "must name a feature individual" in p.message for p in report.problems)


def test_feature_neither_computed_nor_measured(mutated) -> None:
    path = mutated("office", (f'<kbrec:computedBy rdf:resource="{K}perpendicularity"/>', ""))
    report = validate(path, reasoner="none")
    assert any(p.subject.startswith("i1Perpendicularity") and "computable" in p.message for p in report.problems)


@requires_java
def test_inconsistent_ontology_is_a_reasoner_problem(mutated) -> None:
    report = validate(mutated("office", INCONSISTENT), reasoner="hermit")
    assert not report.conforms
    assert any(p.check == "reasoner" and "inconsistent" in p.message for p in report.problems)


def test_inconsistent_ontology_without_java_uses_owlrl(mutated) -> None:
    report = validate(mutated("office", INCONSISTENT), reasoner="owlrl")
    assert report.reasoner is not None and report.reasoner.reasoner == "owlrl"
    assert any(p.check == "reasoner" for p in report.problems)


def test_vocabulary_without_domain_is_clean_with_a_note() -> None:
    report = validate("core", reasoner="none")
    assert report.conforms and report.domain is None
    assert [p.severity for p in report.problems] == ["info"]
