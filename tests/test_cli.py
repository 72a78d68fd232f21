"""The command line: help that teaches, stable exit codes, results on stdout and diagnostics on stderr."""

from __future__ import annotations

import json

import pytest

from kbrec.cli import main

K = "https://w3id.org/kbrec/ontologies/core#"


def test_help_lists_commands_and_examples(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for word in ("validate", "domain", "demo", "examples:", "office, home, tabletop"):
        assert word in out


@pytest.mark.parametrize("command", ["validate", "domain", "synth", "scenes", "train", "eval", "cv", "demo", "render", "segment",
                                     "recognize", "simulate", "query", "refine", "replay"])
def test_each_subcommand_has_help(command: str, capsys) -> None:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert "usage: kbrec " + command in capsys.readouterr().out


def test_no_command_prints_help_and_exits_2(capsys) -> None:
    assert main([]) == 2
    assert "usage: kbrec" in capsys.readouterr().out


def test_domain_json(capsys) -> None:
    assert main(["domain", "office", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["name"] == "office" and len(data["recognisable_classes"]) == 7


def test_domain_text(capsys) -> None:
    assert main(["domain", "tabletop"]) == 0
    out = capsys.readouterr().out
    assert "Fork ⊑ Cutlery" in out and "isLeftOf Plate" in out


def test_domain_bad_file_exits_2_with_message(tmp_path, capsys) -> None:
    bad = tmp_path / "broken.owl"
    bad.write_text("<rdf:RDF><oops")
    assert main(["domain", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "broken.owl: not well-formed RDF/XML" in err and "Traceback" not in err


def test_validate_exit_codes(mutated, capsys) -> None:
    assert main(["validate", "--reasoner", "none", "office", "home"]) == 0
    bad = mutated("office", (f'<kbrec:frequencyOfOccurrence rdf:resource="{K}veryHigh"/>',
                             f'<kbrec:frequencyOfOccurrence rdf:resource="{K}sometimes"/>'))
    capsys.readouterr()
    assert main(["validate", "--reasoner", "none", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "office.owl: 1 problem(s)" in out and "TableTop" in out
    assert main(["validate", "--reasoner", "none", str(bad.parent / "missing.owl")]) == 2


def test_validate_json(mutated, capsys) -> None:
    bad = mutated("office", (f'<kbrec:frequencyOfOccurrence rdf:resource="{K}veryHigh"/>',
                             f'<kbrec:frequencyOfOccurrence rdf:resource="{K}sometimes"/>'))
    assert main(["validate", "--json", "--reasoner", "none", str(bad)]) == 1
    (report,) = json.loads(capsys.readouterr().out)
    assert report["conforms"] is False and report["problems"][0]["file"] == "office.owl"


def test_synth_writes_a_scene_file(tmp_path, capsys) -> None:
    from kbrec.scenes import read_scenes

    out = tmp_path / "office.jsonl"
    assert main(["synth", "office", "-n", "120", "--seed", "4", "-o", str(out), "-q"]) == 0
    assert "wrote 120 scenes" in capsys.readouterr().out
    batch = read_scenes(out)
    assert batch.n_scenes == 120 and batch.class_names[0] == "ChairBackRest"
    again = tmp_path / "again.jsonl"
    main(["synth", "office", "-n", "120", "--seed", "4", "-o", str(again), "-q"])
    strip = lambda p: [l for l in p.read_text().splitlines()[1:]]  # noqa: E731 - the header holds a timestamp
    assert strip(out) == strip(again)


def test_synth_bad_ontology_exits_2(tmp_path, capsys) -> None:
    assert main(["synth", str(tmp_path / "none.owl"), "-n", "5", "-o", str(tmp_path / "x.jsonl")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_scenes_summary_and_skip_invalid(tmp_path, capsys) -> None:
    out = tmp_path / "office.jsonl"
    main(["synth", "office", "-n", "40", "-o", str(out), "-q"])
    capsys.readouterr()
    assert main(["scenes", str(out), "--domain", "office", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["scenes"] == 40 and sum(summary["objects_per_class"].values()) == summary["objects"]
    lines = out.read_text().splitlines()
    lines[3] = lines[3].replace('"label":"TableTop"', '"label":"Desk"').replace('"label":"Wall"', '"label":"Desk"')
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join(lines) + "\n")
    assert main(["scenes", str(bad), "--domain", "office"]) == 2
    assert "unknown class 'Desk'" in capsys.readouterr().err
    assert main(["scenes", str(bad), "--domain", "office", "--skip-invalid"]) == 0
    captured = capsys.readouterr()
    assert "39 scenes" in captured.out and "skipped scenes[2] (line 4)" in captured.err


def test_train_from_ontology_and_from_scene_file(tmp_path, capsys) -> None:
    from kbrec import load_domain
    from kbrec.recognizers import CRFRecognizer, LocalRecognizer, load_model

    model = tmp_path / "office.npz"
    assert main(["train", "office", "-n", "300", "--seed", "1", "-o", str(model)]) == 0
    out = capsys.readouterr().out
    assert "trained on 300 scenes" in out and "features #2" in out and "training accuracy" in out
    assert isinstance(load_model(model, domain=load_domain("office")), CRFRecognizer)
    scenes = tmp_path / "labelled.jsonl"
    main(["synth", "office", "-n", "200", "-o", str(scenes), "-q"])
    local = tmp_path / "local.npz"
    assert main(["train", "office", "--scenes", str(scenes), "--recognizer", "local", "--features", "#1", "-o", str(local)]) == 0
    assert isinstance(load_model(local), LocalRecognizer)
    assert main(["train", "office", "--features", "#9", "-o", str(tmp_path / "x.npz")]) == 2
    assert "No feature set '#9'" in capsys.readouterr().err


@pytest.mark.slow
def test_eval_and_cv(tmp_path, capsys) -> None:
    scenes, model, plots = tmp_path / "test.jsonl", tmp_path / "office.npz", tmp_path / "plots"
    main(["synth", "office", "-n", "100", "--seed", "8", "-o", str(scenes), "-q"])
    main(["train", "office", "-n", "400", "-o", str(model)])
    capsys.readouterr()
    assert main(["eval", str(model), "--scenes", str(scenes), "--plots", str(plots)]) == 0
    out = capsys.readouterr().out
    assert "micro precision/recall" in out and "F-measure" in out
    assert (plots / "confusion.png").stat().st_size > 1000 and (plots / "per_class.png").stat().st_size > 1000
    assert main(["eval", "office", "--train-synthetic", "200", "--scenes", str(scenes), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["protocol"] == "train on the ontology, test on the file" and report["n_objects"] > 0
    assert main(["cv", "--scenes", str(scenes), "--folds", "3"]) == 0
    assert "micro precision/recall" in capsys.readouterr().out
    assert main(["eval", str(model), "--scenes", str(tmp_path / "none.jsonl")]) == 2
    assert "no such file" in capsys.readouterr().err


@pytest.mark.slow
def test_a_reader_that_leaves_early_gets_no_traceback(tmp_path) -> None:
    """``kbrec domain home --json | head -c 10``: the command finishes quietly when its reader closes the pipe."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "import sys; from kbrec.cli import main; sys.exit(main())",
                             "domain", "home", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.read(10).startswith(b"{")
    proc.stdout.close()  # the reader leaves with ~88 kB still to come, more than a pipe buffers
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err
