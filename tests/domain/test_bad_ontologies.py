"""Each kind of bad content gets an OntologyLoadError that names the file, the thing and the fix."""

from __future__ import annotations

import pytest

from kbrec import OntologyLoadError, load_domain

K = "https://w3id.org/kbrec/ontologies/core#"
TABLETOP_HEIGHT = '<owl:hasValue rdf:datatype="http://www.w3.org/2001/XMLSchema#decimal">0.74</owl:hasValue>'


def test_unknown_qualitative_value(mutated) -> None:
    path = mutated("office", (f'<kbrec:frequencyOfOccurrence rdf:resource="{K}veryHigh"/>',
                              f'<kbrec:frequencyOfOccurrence rdf:resource="{K}sometimes"/>'))
    with pytest.raises(OntologyLoadError) as info:
        load_domain(path)
    text = str(info.value)
    assert "office.owl" in text and "TableTop" in text and "'sometimes', which is not a qualitative value" in text
    assert "use one of null, veryLow, low, medium, high, veryHigh" in text


def test_missing_frequency_of_occurrence(mutated) -> None:
    path = mutated("office", (f'        <kbrec:frequencyOfOccurrence rdf:resource="{K}low"/>\n', ""))
    with pytest.raises(OntologyLoadError, match=r"class TableSide \(office\.owl\) has no kbrec:frequencyOfOccurrence"):
        load_domain(path)


def test_missing_variability(mutated) -> None:
    path = mutated("office", (f'<kbrec:variability rdf:resource="{K}high"/>', ""))
    with pytest.raises(OntologyLoadError, match="typical value hasArea of class Floor .* has no kbrec:variability"):
        load_domain(path)


def test_typical_value_that_is_not_a_number(mutated) -> None:
    path = mutated("office", (TABLETOP_HEIGHT, '<owl:hasValue rdf:datatype="http://www.w3.org/2001/XMLSchema#decimal">tall</owl:hasValue>'), count=0)
    with pytest.raises(OntologyLoadError, match="typical value hasCentroidHeight of class TableTop .* is 'tall', not a number"):
        load_domain(path)


def test_string_typical_value(mutated) -> None:
    path = mutated("office", (TABLETOP_HEIGHT, '<owl:hasValue xml:lang="en">about knee high</owl:hasValue>'), count=0)
    with pytest.raises(OntologyLoadError, match="'about knee high', not a number"):
        load_domain(path)


def test_feature_without_computation(mutated) -> None:
    path = mutated("office", (f'<kbrec:computedBy rdf:resource="{K}perpendicularity"/>', ""))
    with pytest.raises(OntologyLoadError, match="feature i1Perpendicularity .* has neither kbrec:computedBy nor kbrec:isMeasured"):
        load_domain(path)


def test_feature_with_wrong_kind_of_computation(mutated) -> None:
    path = mutated("office", (f'<kbrec:computedBy rdf:resource="{K}perpendicularity"/>', f'<kbrec:computedBy rdf:resource="{K}elongation"/>'))
    with pytest.raises(OntologyLoadError, match="'elongation' is not a pairwise computation kbrec implements"):
        load_domain(path)


def test_feature_set_naming_an_unknown_feature(mutated) -> None:
    path = mutated("office", ('<kbrec:includesFeature rdf:resource="https://w3id.org/kbrec/ontologies/office#i5ElongationRatio"/>',
                              '<kbrec:includesFeature rdf:resource="https://w3id.org/kbrec/ontologies/office#i9Colour"/>'))
    with pytest.raises(OntologyLoadError, match="feature set featureSet4 .* includes 'i9Colour', which is not a valid feature"):
        load_domain(path)


def test_every_problem_is_reported_at_once(mutated) -> None:
    path = mutated("office", (f'<kbrec:frequencyOfOccurrence rdf:resource="{K}high"/>',
                              f'<kbrec:frequencyOfOccurrence rdf:resource="{K}often"/>'), count=0)
    with pytest.raises(OntologyLoadError) as info:
        load_domain(path)
    assert len(info.value.problems) == 4  # Floor, Wall, ChairBackRest, ComputerScreen
