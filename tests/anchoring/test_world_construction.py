"""Building a world model: the constructor takes a fitted matcher and trains nothing; ``for_domain`` trains one."""

from __future__ import annotations

import pytest

from kbrec import load_domain
from kbrec.anchoring import AnchorMatcher, DetectionError, World, WorldParams, train_matcher


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


def test_the_constructor_needs_a_matcher(tabletop) -> None:
    with pytest.raises(TypeError, match="matcher"):
        World(tabletop)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match=r"World.for_domain\(domain, model\) trains one"):
        World(tabletop, matcher=None)  # type: ignore[arg-type]


def test_for_domain_trains_the_same_matcher_as_train_matcher(tabletop) -> None:
    world = World.for_domain(tabletop, params=WorldParams(gate=0.3), random_state=0)
    assert isinstance(world.matcher, AnchorMatcher) and world.params.gate == 0.3 and len(world) == 0
    reference = train_matcher(tabletop, random_state=0)
    assert world.matcher.support_vectors_.tolist() == reference.support_vectors_.tolist()


def test_a_model_of_other_classes_is_refused_before_any_training(tabletop, monkeypatch) -> None:
    class Other:
        classes_ = ("A", "B")

    monkeypatch.setattr("kbrec.anchoring._world.train_matcher", lambda *a, **k: pytest.fail("trained"))
    with pytest.raises(DetectionError, match="the model knows the classes"):
        World.for_domain(tabletop, Other())
