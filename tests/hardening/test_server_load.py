"""Several robots write into one real oxigraph server while planners read: no answer shows a graph half-written or
mixed, and every robot's last write is what the server holds at the end (a short run of benchmarks/bench_load.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from kbrec.writeback import oxigraph_executable

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(oxigraph_executable() is None, reason="needs the oxigraph server (pip install oxigraph)")]


def test_concurrent_writers_and_readers_lose_nothing_and_see_no_half_world() -> None:
    from bench_load import oxigraph_server, run_load

    with oxigraph_server() as url:
        result = run_load(url, writers=3, readers=2, anchors=150, seconds=8.0)
    assert result["writes"] >= 3 * 2 and result["reads"] >= 2 * 2, result  # every process got work done
    assert result["problems"] == [] and result["lost"] == []
