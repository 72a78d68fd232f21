"""``kbrec demo``: the main job. For now: load, validate and describe every shipped domain ontology."""

from __future__ import annotations

import sys
import time
import warnings

from kbrec._errors import KbrecError, ReasonerUnavailableWarning
from kbrec.domain import DomainModel, describe
from kbrec.features import FeatureExtractor
from kbrec.synth import SceneGenerator
from kbrec.validation import validate

__all__ = ["run_demo"]


def run_demo(domains: list[str], *, reasoner: str = "auto") -> int:
    """Validate and describe each domain; print a summary. Returns the exit code (0 when all are clean)."""
    status = 0
    summary = []
    for i, name in enumerate(domains, 1):
        print(f"[{i}/{len(domains)}] {name}: loading, validating (SHACL shapes + OWL reasoner) ...", file=sys.stderr, flush=True)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ReasonerUnavailableWarning)
                report = validate(name, reasoner=reasoner)  # type: ignore[arg-type]
            for w in caught:
                print(f"  note: {w.message}", file=sys.stderr)
        except KbrecError as exc:
            print(f"  error: {exc}", file=sys.stderr)
            status = 2
            continue
        seconds = time.perf_counter() - start
        print(report.format())
        print()
        if report.domain is not None:
            print(describe(report.domain))
            print()
            print(_synthesis(report.domain))
            print()
        if not report.conforms:
            status = max(status, 1)
        reasoner_name = report.reasoner.reasoner if report.reasoner else "no reasoner"
        summary.append(f"  {name:<9} {'clean' if report.conforms else 'PROBLEMS':<9} {reasoner_name:<8} {seconds:5.2f} s")
    print("Summary:")
    print("\n".join(summary))
    return status


def _synthesis(domain: DomainModel, n_scenes: int = 1500) -> str:
    """Sample synthetic scenes with all features and say what came out."""
    start = time.perf_counter()
    batch = SceneGenerator(domain, random_state=0).sample(n_scenes)
    graph = FeatureExtractor(domain).transform(batch)
    seconds = time.perf_counter() - start
    counts = {name: 0 for name in domain.class_names}
    for label in batch.labels:
        counts[domain.class_names[label]] += 1
    top = ", ".join(f"{name} {count}" for name, count in sorted(counts.items(), key=lambda kv: -kv[1]))
    return (f"Synthetic scenes: {n_scenes} scenes, {batch.n_nodes} objects, {len(graph.edges)} edges, "
            f"{graph.node_features.shape[1]} unary + {graph.edge_features.shape[1]} pairwise features "
            f"(feature set {FeatureExtractor(domain).feature_set.notation}) in {seconds:.2f} s\n  objects: {top}")
