"""Generate synthetic scenes straight into a scene file, block by block, with a progress bar."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from pathlib import Path

from tqdm import tqdm

from kbrec._random import RandomState
from kbrec.domain import DomainModel
from kbrec.scenes import SceneBatch, make_header, write_scenes
from kbrec.synth._generate import SceneGenerator

__all__ = ["write_synthetic"]


def write_synthetic(domain: DomainModel, n_scenes: int, path: str | Path, *, random_state: RandomState = 0,
                    block_size: int = 10_000, progress: bool = True) -> str:
    """Write ``n_scenes`` synthetic scenes of ``domain`` to a JSON Lines scene file; returns a one-line summary."""
    start = time.perf_counter()
    generator = SceneGenerator(domain, random_state=random_state, block_size=block_size)
    totals = {"objects": 0, "edges": 0}
    bar = tqdm(total=n_scenes, unit="scene", desc="synth", file=sys.stderr, disable=not progress, leave=False)

    def blocks() -> Iterator[SceneBatch]:
        for batch in generator.iter_blocks(n_scenes):
            assert isinstance(batch, SceneBatch)
            totals["objects"] += batch.n_nodes
            totals["edges"] += 0 if batch.edges is None else len(batch.edges)
            yield batch
            bar.update(batch.n_scenes)

    header = make_header(domain.ontology_iri, domain.class_names, source="synthetic",
                         seed=random_state if isinstance(random_state, int) else None,
                         created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    try:
        count = write_scenes(path, blocks(), header)
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    return (f"wrote {count} scenes ({totals['objects']} objects, {totals['edges']} edges) of domain {domain.name} "
            f"to {path} in {seconds:.1f} s")
