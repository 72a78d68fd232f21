"""StoreMirror: the robot's named graph follows its world model frame by frame, and a store that is down does not
stop the robot."""

from __future__ import annotations

import dataclasses
import socket

import pytest

from kbrec import load_domain
from kbrec.anchoring import Detections, World, train_crf, train_matcher
from kbrec.geometry import Camera
from kbrec.synth import SceneGenerator
from kbrec.writeback import SparqlStore, StoreMirror, WorldStore, WriteContext

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

COUNT = ("PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#> "
         "SELECT (COUNT(?a) AS ?n) WHERE { ?a a kbrec:Anchor }")


@pytest.fixture(scope="module")
def setup():
    tabletop = load_domain("tabletop")
    model = train_crf(tabletop, n_scenes=150, random_state=0)
    matcher = train_matcher(tabletop, n_scenes=40)
    batch = SceneGenerator(tabletop, random_state=11).sample(1)
    cameras = [Camera((1.4, y, 1.3), (0, 0, 0.75)) for y in (-0.6, 0.0, 0.6)]
    return tabletop, model, matcher, Detections.from_scene(batch), cameras


def test_the_graph_follows_the_world_after_every_changed_frame(setup) -> None:
    tabletop, model, matcher, detections, cameras = setup
    world = World(tabletop, model, matcher=matcher)
    store = WorldStore()
    mirror = StoreMirror(world, store, WriteContext(robot="waiter"))
    for t, camera in enumerate(cameras):
        world.observe(detections, camera, timestamp=float(t))
        assert store.query(COUNT) == [{"n": len(world)}]
        assert mirror.last_report is not None and mirror.last_report.anchors == len(world)
    mirror.close()
    before = {str(q) for q in store.store}
    moved = dataclasses.replace(detections, centroid=detections.centroid + [0.05, 0.0, 0.0])
    world.observe(moved, cameras[1], timestamp=10.0)  # the world changes, the closed mirror writes nothing
    assert {str(q) for q in store.store} == before and mirror.flush() is None


def test_interval_holds_writes_back_until_flush(setup) -> None:
    tabletop, model, matcher, detections, cameras = setup
    world = World(tabletop, model, matcher=matcher)
    store = WorldStore()
    with StoreMirror(world, store, interval=5.0) as mirror:
        world.observe(detections, cameras[0], timestamp=0.0)  # the first change is written at once
        first = len(store)
        world.observe(detections, cameras[1], timestamp=1.0)  # within the interval: held back
        assert len(store) == first and mirror.last_report.anchors <= len(world)
    assert store.query(COUNT) == [{"n": len(world)}]  # leaving the block flushed it


def test_a_store_that_is_down_does_not_stop_the_robot(setup) -> None:
    tabletop, model, matcher, detections, cameras = setup
    with socket.socket() as sock:  # a loopback port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    world = World(tabletop, model, matcher=matcher)
    mirror = StoreMirror(world, SparqlStore(f"http://127.0.0.1:{port}", retries=0, timeout=2.0))
    result = world.observe(detections, cameras[0], timestamp=0.0)
    assert result.objects and len(world) > 0
    assert mirror.last_error is not None and "127.0.0.1" in str(mirror.last_error)
    assert mirror.flush() is None  # still down: kept pending, no exception
