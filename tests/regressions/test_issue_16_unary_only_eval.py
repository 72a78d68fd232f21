"""Issue 16, defect 6: ``kbrec eval ONTOLOGY --train-synthetic N --features SET`` with a unary-only feature set that
is not the domain's first ended in ``ValueError: X has 6 pairwise features [...], but CRFRecognizer expects 0``: the
trained model's feature set was guessed as the first set with its unary features, pairwise ones included."""

from __future__ import annotations

from kbrec.cli import main


def test_eval_with_a_unary_only_feature_set_listed_second(tmp_path, capsys) -> None:
    scenes = tmp_path / "test.jsonl"
    assert main(["synth", "tabletop", "-n", "10", "--seed", "5", "-o", str(scenes), "-q"]) == 0
    # tabletop lists '#2' (with pairwise features) before '#1' (unary only)
    assert main(["eval", "tabletop", "--train-synthetic", "40", "--features", "#1", "--scenes", str(scenes)]) == 0
    captured = capsys.readouterr()
    assert "micro precision/recall" in captured.out and "Traceback" not in captured.err
