"""Objects that fit no class are ``unknown``, with their closest classes and how far off they are: in the API, the
command line's output, the scene file and the store (as kbrec:UnknownObject)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kbrec import load_domain
from kbrec._pipeline import recognize_scenes
from kbrec.cli import main
from kbrec.scenes import make_header, scene_dicts, write_scene_dicts
from kbrec.synth import SceneGenerator
from kbrec.writeback import WorldStore

pytestmark = pytest.mark.slow  # trains a CRF (a few seconds)


@pytest.fixture(scope="module")
def setting(tmp_path_factory):
    from kbrec.recognizers import CRFRecognizer

    tabletop = load_domain("tabletop")
    from kbrec.features import FeatureExtractor

    train = SceneGenerator(tabletop, random_state=0).sample(300)
    extractor = FeatureExtractor(tabletop)
    model = CRFRecognizer(random_state=0).fit(extractor.transform(train), train.labels)
    workdir = tmp_path_factory.mktemp("unknown")
    model_path = model.save(workdir / "crf.npz", domain=tabletop)
    scenes = list(scene_dicts(SceneGenerator(tabletop, random_state=5).sample(1)))
    giant = scenes[0]["objects"][0]
    giant.pop("label", None)
    giant["geometry"]["extents"] = [2.5, 1.9, 1.6]  # a wardrobe on the table: no tabletop class is like it
    path = workdir / "scene.jsonl"
    write_scene_dicts(path, scenes, make_header(tabletop.ontology_iri, tabletop.class_names))
    return tabletop, model, model_path, path, giant["id"]


def test_an_object_far_from_every_class_is_unknown_with_its_closest_classes(setting) -> None:
    from kbrec.scenes import read_scenes

    tabletop, model, _, path, giant = setting
    batch = read_scenes(path, classes=tabletop.class_names, domain=tabletop)
    result = recognize_scenes(batch, tabletop, model)
    i = list(batch.object_ids).index(giant)
    assert result.scene.labels[i] == -1 and result.unknown[i]
    closest = result.closest(i)
    assert len(closest) == 3 and closest[0][1] > 1.0 and closest[0][1] <= closest[1][1] <= closest[2][1]
    assert result.unknown.sum() < batch.n_nodes  # the table's ordinary objects are still recognised
    forced = recognize_scenes(batch, tabletop, model, reject=False)
    assert (forced.scene.labels >= 0).all()


def test_unknown_in_the_cli_output_the_scene_file_and_the_store(setting, tmp_path, capsys) -> None:
    _, _, model_path, path, giant = setting
    out_file = tmp_path / "r.jsonl"
    assert main(["recognize", str(model_path), "--scenes", str(path), "-o", str(out_file), "--store", str(tmp_path / "kb")]) == 0
    captured = capsys.readouterr()
    line = next(x for x in captured.out.splitlines() if x.strip().startswith(giant))
    assert "unknown" in line and "fits no class; closest" in line
    assert "fit no class (unknown)" in captured.err
    scene = json.loads(out_file.read_text().splitlines()[1])
    obj = next(o for o in scene["objects"] if o["id"] == giant)
    assert "label" not in obj and obj["unknown"]["closest"][0]["atypicality"] > 1.0
    store = WorldStore(tmp_path / "kb")
    rows = store.query("PREFIX k: <https://w3id.org/kbrec/ontologies/core#> SELECT ?a ?c ?x WHERE { ?a a k:UnknownObject ; "
                       "k:hasClassProbability ?p . ?p k:ofClass ?c ; k:atypicality ?x }")
    assert any(str(r["a"]).endswith("/" + giant) for r in rows)
    assert min(float(r["x"]) for r in rows if str(r["a"]).endswith("/" + giant)) > 1.0
    typed = store.query("PREFIX k: <https://w3id.org/kbrec/ontologies/core#> SELECT ?t WHERE { ?a a k:UnknownObject , ?t }")
    assert not any("tabletop#" in str(r["t"]) for r in typed)  # not typed with a class it does not fit


FLAGS = {  # a segmentation's flag -> (what recognition notes, what the command line prints)
    "undersized": ("segmentation found them smaller than the domain's smallest object", "smaller than any object of the domain"),
    "off_support": ("segmentation found them where no Table is in view", "not on the domain's support (none in view)"),
}


@pytest.mark.parametrize("flag", sorted(FLAGS))
def test_an_object_segmentation_flagged_is_unknown_when_read_back(flag, setting, tmp_path, capsys) -> None:
    """``kbrec segment`` writes ``"undersized": true`` on parts smaller than the domain's smallest object, and
    ``"off_support": true`` on what it found in a tabletop frame with no table top in view; ``kbrec recognize
    --scenes`` on that file calls them unknown, as ``recognize --cloud`` does."""
    from kbrec.scenes import read_scenes

    note, printed = FLAGS[flag]
    tabletop, model, model_path, path, _ = setting
    scenes = [json.loads(line) for line in path.read_text().splitlines()[1:]]
    plain = read_scenes(path, classes=tabletop.class_names, domain=tabletop)
    before = recognize_scenes(plain, tabletop, model)
    small = next(o for o, label in zip(scenes[0]["objects"], before.scene.labels) if label >= 0)  # recognised so far
    small[flag] = True
    flagged = tmp_path / "flagged.jsonl"
    write_scene_dicts(flagged, scenes, make_header(tabletop.ontology_iri, tabletop.class_names))
    batch = read_scenes(flagged, classes=tabletop.class_names, domain=tabletop)
    i = list(batch.object_ids).index(small["id"])
    assert getattr(batch, flag) is not None and getattr(batch, flag).tolist() == [k == i for k in range(batch.n_nodes)]
    other = "off_support" if flag == "undersized" else "undersized"
    assert getattr(batch, other) is None
    assert getattr(batch.scene(0), flag)[i] and next(scene_dicts(batch))["objects"][i][flag] is True
    joined = type(batch).concatenate([plain, batch])
    assert getattr(joined, flag).tolist() == [False] * plain.n_nodes + getattr(batch, flag).tolist()
    result = recognize_scenes(batch, tabletop, model)
    assert result.scene.labels[i] == -1
    np.testing.assert_array_equal(np.delete(result.scene.labels, i), np.delete(before.scene.labels, i))
    assert any(note in n for n in result.notes)
    assert recognize_scenes(batch, tabletop, model, reject=False).scene.labels[i] >= 0
    out_file = tmp_path / "r.jsonl"
    assert main(["recognize", str(model_path), "--scenes", str(flagged), "-o", str(out_file)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.strip().startswith(small["id"]))
    assert printed in line
    obj = next(o for o in json.loads(out_file.read_text().splitlines()[1])["objects"] if o["id"] == small["id"])
    assert obj[flag] is True and "unknown" in obj and "label" not in obj
