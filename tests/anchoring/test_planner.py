"""The planner's questions to the world model, in Python: classes with subclasses, on/near, nearest, changes."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.anchoring import Change, Detections, World, train_matcher
from kbrec.geometry import Camera, rotation_z


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


@pytest.fixture(scope="module")
def matcher(tabletop):
    return train_matcher(tabletop, n_scenes=60, random_state=0)


def one_hot(domain, *names_probs):
    v = np.full(len(domain.class_names), 0.0)
    for name, p in names_probs:
        v[domain.class_names.index(name)] = p
    return v / v.sum()


def frame(domain):
    centroid = np.array([[0.0, -0.3, 0.7625], [0.0, -0.3, 0.8075], [0.25, -0.2, 0.80], [-0.5, 0.3, 0.80]])
    extents = np.array([[0.26, 0.26, 0.025], [0.15, 0.15, 0.065], [0.08, 0.08, 0.10], [0.08, 0.08, 0.10]])
    conf = np.stack([one_hot(domain, ("Plate", 0.9), ("Bowl", 0.1)), one_hot(domain, ("Bowl", 0.7), ("Plate", 0.3)),
                     one_hot(domain, ("Mug", 0.8), ("Glass", 0.2)), one_hot(domain, ("Mug", 0.6), ("Vase", 0.4))])
    return Detections(centroid, rotation_z(np.zeros(4)), extents, conf, None,
                      support_centre=np.array([0.0, 0.0, 0.75]),
                      support_polygon=np.array([[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]))


@pytest.fixture
def world(tabletop, matcher):
    w = World(tabletop, None, matcher=matcher)
    w.observe(frame(tabletop), Camera((0.0, -1.3, 1.3), (0.0, 0.0, 0.75)), timestamp=10.0)
    return w


def test_objects_of_a_class_include_its_subclasses(world, tabletop) -> None:
    plates = world.objects("Plate", min_probability=0.5)
    assert len(plates) == 1 and plates[0][0].class_name == "Plate"
    assert plates[0][0].class_iri == "https://w3id.org/kbrec/ontologies/tabletop#Plate"
    tableware = world.objects("Tableware", min_probability=0.95)  # plate or bowl, summed over both
    assert {a.class_name for a, _ in tableware} == {"Plate", "Bowl"}
    assert all(abs(p - 1.0) < 1e-9 for _, p in tableware)
    assert world.objects("https://w3id.org/kbrec/ontologies/tabletop#Mug", min_probability=0.7)[0][1] == pytest.approx(0.8)


def test_on_and_near_follow_the_geometry(world) -> None:
    plate = world.objects("Plate", 0.5)[0][0]
    assert [a.class_name for a in world.on(plate.id)] == ["Bowl"]
    bowl = world.on(plate.id)[0]
    assert [a.class_name for a in world.under(bowl.id)] == ["Plate"]
    assert {a.class_name for a in world.near(plate.id)} >= {"Bowl", "Mug"}
    with pytest.raises(ValueError, match="relation not supported"):
        from kbrec.anchoring._planner import related

        related(world, plate.id, "inside")


def test_nearest_object_of_a_class(world) -> None:
    mug, distance = world.nearest("Mug", (0.3, -0.2, 0.8), min_probability=0.5)
    assert mug.centroid[0] == pytest.approx(0.25) and distance < 0.1
    assert world.nearest("Knife", (0.0, 0.0, 0.8)) is None


def test_changes_are_logged_and_pushed_to_subscribers(world, tabletop) -> None:
    assert [c.kind for c in world.changed_since(10.0)] == ["new"] * 4
    seen: list[Change] = []
    stop = world.subscribe(seen.append)
    det = frame(tabletop).take(np.array([0, 1, 2]))  # the far mug is not seen again...
    for t in (11.0, 12.0, 13.0, 14.0, 15.0):          # ...though it is in view: after five misses it is retired
        world.observe(det, Camera((0.0, -1.3, 1.3), (0.0, 0.0, 0.75)), timestamp=t)
    kinds = [c.kind for c in seen]
    assert kinds.count("updated") == 15 and kinds.count("retired") == 1
    assert [c.anchor.class_name for c in seen if c.kind == "retired"] == ["Mug"]
    assert {c.kind for c in world.changed_since(15.0)} == {"updated", "retired"}
    stop()
    world.observe(det, Camera((0.0, -1.3, 1.3), (0.0, 0.0, 0.75)), timestamp=16.0)
    assert len(seen) == 16
