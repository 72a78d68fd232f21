"""The README's worked examples run as written and their two answers (Python API, SPARQL) agree."""

from __future__ import annotations

import pytest

import runpy
from pathlib import Path

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_bring_a_mug_answers_alike_in_python_and_sparql(capsys) -> None:
    main = runpy.run_path(str(EXAMPLES / "bring_a_mug.py"))["main"]
    answer = main()
    out = capsys.readouterr().out
    assert answer["python"] == answer["sparql"]
    table, mug = answer["python"]
    assert f"Python: {table} has the most mugs" in out and f"fetch {mug}" in out
    assert out.count("objects recognised") == 4
