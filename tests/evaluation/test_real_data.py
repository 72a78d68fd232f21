"""The figures the README quotes on real data (``../shared/data/robot-at-home/``, grouped 5-fold cross-validation
by room), as a floor under them. Skipped, with the reason, where the data is absent."""

from __future__ import annotations

from pathlib import Path

import pytest

from kbrec import load_domain
from kbrec.evaluation import cross_validate, evaluate_model
from kbrec.recognizers import train

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "robot-at-home" / "objects-dev.jsonl"
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not DATA.is_file(), reason=f"the real development data is not here ({DATA}); it is "
                                                            "read from ../shared/data, never copied into the repository")]


def test_the_crf_trained_on_real_rooms_reaches_72_percent_with_context_paying() -> None:
    """``kbrec cv --group-by room`` (the README's 75.5 %, next to a RandomForest's 71.5 %; baselines left out here
    for time: ``kbrec cv`` prints them)."""
    report = cross_validate(load_domain("home"), DATA, folds=5, group_by="room")
    assert report.micro_recall >= 0.72
    paid = [n for n in report.context["fold_training"] if "points over no context" in n]
    assert len(paid) >= 4, report.context["fold_training"]  # the held-out scenes of most folds kept context
    assert report.context["bp_unconverged_scenes"] == 0


def test_the_home_ontology_alone_recognises_a_third_and_sets_aside_the_foreign_planarity() -> None:
    domain = load_domain("home")
    model, _, _ = train(domain, n_scenes=1500, random_state=0)
    report = evaluate_model(model, domain, DATA)
    assert report.micro_recall >= 0.30
    assert any("'planarity' set aside" in note for note in report.context["feature_screens"])
