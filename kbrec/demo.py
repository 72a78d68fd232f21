"""``kbrec demo``: the main job. For now: load, validate and describe every shipped domain ontology, sample synthetic
scenes, and render and segment one synthetic depth frame per domain."""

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
            print(_perception(report.domain))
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


def _perception(domain: DomainModel) -> str:
    """Render one synthetic scene as a depth frame, segment it, and score the segments against the ground truth."""
    import numpy as np

    from kbrec.perception import default_params, match_truth, render_scene, scene_camera, segment

    batch = SceneGenerator(domain, random_state=1).sample(1)
    start = time.perf_counter()
    frame = render_scene(batch, domain, scene_camera(batch, 0), random_state=0)
    render_s = time.perf_counter() - start
    params = default_params(domain)
    seg = segment(frame.cloud, params, transform=np.eye(4))
    found, total = match_truth(seg, frame.visible_points).recovered(200)
    return (f"Perception: rendered a {len(frame.cloud)}-point depth frame of one synthetic scene in {render_s:.2f} s; "
            f"segmented it ({params.mode}) into {seg.n_segments} primitives in {seg.seconds:.2f} s; {found} of {total} "
            f"objects with >= 200 visible points came out as one primitive")
