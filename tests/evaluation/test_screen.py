"""Screening measured features against the ontology, and feature maps: a model trained on synthetic scenes sets
aside a measured feature that a file defines differently, keeps one that follows the ontology, and says which."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from kbrec import KbrecError, load_domain
from kbrec.evaluation import extractor_for, screen_measured
from kbrec.recognizers import train
from kbrec.scenes import load_feature_map, read_scenes
from kbrec.synth import SceneGenerator

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'


@pytest.fixture(scope="module")
def home_model():
    domain = load_domain("home")
    model, _, _ = train(domain, n_scenes=300, random_state=0)
    return domain, model


@pytest.fixture(scope="module")
def test_scenes(home_model):
    domain, _ = home_model
    return SceneGenerator(domain, random_state=4).sample(60)


def test_a_feature_that_follows_the_ontology_is_kept(home_model, test_scenes) -> None:
    domain, model = home_model
    assert model.training_source_ == "synthetic"
    screens, batch = screen_measured(model, extractor_for(model, domain), test_scenes)
    assert {s.feature for s in screens} == {"planarity", "colorHueVariation"}
    assert all(not s.set_aside and s.log_bayes_factor > 0 for s in screens)
    assert all(np.array_equal(batch.measured[k], test_scenes.measured[k], equal_nan=True) for k in batch.measured)


def test_a_feature_the_sensor_defines_differently_is_set_aside(home_model, test_scenes) -> None:
    """Planarity as an eigenvalue ratio: low for every object, whatever its class (as Robot@Home measures it)."""
    domain, model = home_model
    rng = np.random.default_rng(0)
    foreign = dataclasses.replace(test_scenes, measured={**test_scenes.measured,
                                                         "planarity": rng.uniform(0.05, 0.35, test_scenes.n_nodes)})
    screens, batch = screen_measured(model, extractor_for(model, domain), foreign)
    by_name = {s.feature: s for s in screens}
    assert by_name["planarity"].set_aside and by_name["planarity"].log_bayes_factor < 0
    assert not by_name["colorHueVariation"].set_aside
    assert np.isnan(batch.measured["planarity"]).all() and "kbrec refine" in by_name["planarity"].note()


def test_a_feature_no_object_carries_is_said_so(home_model, test_scenes) -> None:
    domain, model = home_model
    bare = dataclasses.replace(test_scenes, measured={})  # a box-only detector
    screens, _ = screen_measured(model, extractor_for(model, domain), bare)
    assert {s.feature for s in screens if s.objects == 0} == {"planarity", "colorHueVariation"}
    assert all("no object carries it" in s.note() for s in screens)


def test_feature_maps_rename_rescale_and_drop(tmp_path) -> None:
    domain = load_domain("home")
    head = {"format": "kbrec-scenes", "version": 1, "domain": domain.ontology_iri, "classes": list(domain.class_names)}
    box = {"type": "box", "centroid": [0, 0, 0.5], "extents": [0.4, 0.4, 0.4]}
    scene = {"id": "s", "objects": [{"id": "a", "label": "Chair", "geometry": box,
                                     "features": {"hue_deg": 90.0, "eigen_planarity": 0.2, "volume": 0.05}}]}
    path = tmp_path / "s.jsonl"
    path.write_text(json.dumps(head) + "\n" + json.dumps(scene) + "\n")
    (tmp_path / "map.json").write_text(json.dumps({"hue_deg": {"feature": "colorHueVariation", "scale": 1 / 360},
                                                   "eigen_planarity": None}))
    batch = read_scenes(path, domain=domain, feature_map=load_feature_map(tmp_path / "map.json"))
    assert batch.measured["colorHueVariation"][0] == pytest.approx(0.25)
    assert "eigen_planarity" not in batch.measured and batch.measured["volume"][0] == pytest.approx(0.05)
    for bad, expect in (("[1, 2]", "must be a JSON object"), ('{"a": 3}', "entry 'a' must be a feature name"),
                        ('{"a": {"scale": "x"}}', "'scale' must be a finite number"), ("{", "cannot read")):
        (tmp_path / "bad.json").write_text(bad)
        with pytest.raises(KbrecError, match=expect):
            load_feature_map(tmp_path / "bad.json")
