"""Neighbour affinities stated in an ontology (kbrec:neighbourAffinity "OtherClass logratio"): loaded symmetric into
the domain model, checked by the loader and the shapes, and pooled by kbrec refine as a prior worth the prior weight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kbrec import load_domain
from kbrec._errors import OntologyLoadError

BED = '<owl:Class rdf:about="https://w3id.org/kbrec/ontologies/home#Bed">'
PILLOW = '<owl:Class rdf:about="https://w3id.org/kbrec/ontologies/home#Pillow">'


def _stating(mutated, *texts: str, on: str = BED):
    annotations = "".join(f'\n        <kbrec:neighbourAffinity>{t}</kbrec:neighbourAffinity>' for t in texts)
    return mutated("home", (on, on + annotations))


def test_a_stated_affinity_loads_symmetric(mutated) -> None:
    domain = load_domain(_stating(mutated, "Pillow 1.2", "Bed -0.5"))
    names = domain.class_names
    a = domain.affinity_matrix()
    bed, pillow = names.index("Bed"), names.index("Pillow")
    assert a[bed, pillow] == a[pillow, bed] == 1.2 and a[bed, bed] == -0.5
    assert np.count_nonzero(a) == 3  # every other pair: chance
    assert domain.affinity_of(domain.resolve_class("Pillow").iri, domain.resolve_class("Bed").iri).affinity == 1.2
    assert not load_domain("home").affinity_matrix().any()  # the shipped ontologies state none


@pytest.mark.parametrize("texts, says", [
    (("Pillow",), "must read 'Class affinity'"),
    (("Pillow many",), "must read 'Class affinity'"),
    (("Pillow inf",), "finite log ratio"),
    (("Pillow +1",), "must read 'Class affinity'"),
    (("Pillow 1_0",), "must read 'Class affinity'"),
    (("Unicorn 1.0",), "names 'Unicorn', which is not a class the domain recognises"),
    (("Pillow 1.0", "Pillow 0.5"), "stated twice"),
])
def test_a_malformed_affinity_names_the_class_and_what_to_write(mutated, texts, says: str) -> None:
    with pytest.raises(OntologyLoadError) as err:
        load_domain(_stating(mutated, *texts))
    message = str(err.value)
    assert "Bed" in message and "kbrec:neighbourAffinity" in message and says in message


def test_a_pair_stated_on_both_classes_is_refused(mutated) -> None:
    path = mutated("home", (BED, BED + "\n        <kbrec:neighbourAffinity>Pillow 1.0</kbrec:neighbourAffinity>"),
                   (PILLOW, PILLOW + "\n        <kbrec:neighbourAffinity>Bed 1.0</kbrec:neighbourAffinity>"))
    with pytest.raises(OntologyLoadError, match="the same either way round"):
        load_domain(path)


def test_the_shapes_check_an_affinitys_form(mutated) -> None:
    from kbrec.kb import load_ontology
    from kbrec.validation import validate_with_shapes

    assert validate_with_shapes(load_ontology(_stating(mutated, "Pillow 1.2", "Bed -0.5"))) == []
    problems = validate_with_shapes(load_ontology(_stating(mutated, "Pillow and Bed")))
    assert len(problems) == 1 and "'Class affinity'" in problems[0].message


def test_refinement_pools_a_stated_affinity_and_leaves_an_absent_class_alone(mutated) -> None:
    """Stated by hand, Bed-Pillow 1.2 counts as the prior weight's expected edges; with no labelled bed it stands."""
    import dataclasses

    from kbrec.refinement import estimate_refinement
    from kbrec.synth import generate_scenes

    domain = load_domain(_stating(mutated, "Pillow 1.2"))
    batch = generate_scenes(domain, 60, random_state=3)
    r = estimate_refinement(domain, batch, prior_weight=10)
    pair = next(a for a in r.affinities if {a.first_name, a.second_name} == {"Bed", "Pillow"})
    assert pair.old == 1.2 and pair.prior_weight == 10
    assert pair.affinity == pytest.approx(math.log((pair.observed + 10 * math.exp(1.2)) / (pair.expected + 10)))
    assert pair.weight == pytest.approx(10 + pair.expected) and pair.samples == pair.observed
    bed = domain.class_names.index("Bed")
    absent = estimate_refinement(domain, dataclasses.replace(batch, labels=np.where(batch.labels == bed, -1, batch.labels)))
    assert not [a for a in absent.affinities if "Bed" in (a.first_name, a.second_name)]


def test_an_affinity_on_a_class_the_domain_does_not_recognise_is_refused(mutated) -> None:
    furniture = '<owl:Class rdf:about="https://w3id.org/kbrec/ontologies/home#Furniture">'
    with pytest.raises(OntologyLoadError, match="Furniture is not one; state it on each recognised subclass"):
        load_domain(_stating(mutated, "Pillow 1.0", on=furniture))


def test_a_hand_stated_pair_the_data_never_shows_together_stays_finite_with_no_prior_weight(mutated, tmp_path) -> None:
    """--prior-weight 0 and a stated pair with no edge between them: at least chance's one expected edge, so the
    written file loads back (log 0 would not)."""
    from kbrec.refinement import estimate_refinement, write_refined
    from kbrec.synth import generate_scenes

    floor = '<owl:Class rdf:about="https://w3id.org/kbrec/ontologies/home#Floor">'
    domain = load_domain(_stating(mutated, "Ceiling 0.5", on=floor))
    r = estimate_refinement(domain, generate_scenes(domain, 40, random_state=3), prior_weight=0)
    pair = next(a for a in r.affinities if {a.first_name, a.second_name} == {"Ceiling", "Floor"})
    assert pair.observed == 0 and pair.expected > 0 and math.isfinite(pair.affinity) and pair.affinity < 0.5
    refined = load_domain(write_refined(r, tmp_path / "refined.owl"))
    assert refined.affinity_of(pair.first_iri, pair.second_iri).affinity == pytest.approx(pair.affinity, abs=1e-3)
