"""The published experiments, reproduced on synthetic data, for every shipped domain (issue 5), with the
published method itself: raw features and joint pseudo-likelihood training (kbrec's default CRF, with the
ontology-shaped features and staged training, is measured in the README's "On real data" and "Figures").

For each domain: train on synthetic scenes and test on a disjoint synthetic set (the published "synthetic test"),
compare the feature configurations (Table 3), draw the learning curve (F-measure against training scenes,
Fig. 7), and time generation, training and inference. Writes experiments/results/: results.md, results.json,
learning_curve_<domain>.png and confusion_<domain>.png.

    .venv/bin/python experiments/run_all.py [--quick]      (make experiments)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from kbrec import load_domain  # noqa: E402
from kbrec.evaluation import evaluate_labels, write_plots  # noqa: E402
from kbrec.features import FeatureExtractor  # noqa: E402
from kbrec.recognizers import CRFRecognizer  # noqa: E402
from kbrec.synth import SceneGenerator  # noqa: E402

warnings.simplefilter("ignore")
OUT = Path(__file__).resolve().parent / "results"
PUBLISHED = {"synthetic test (office, #2)": "91.85 % micro, 90.30 % macro P, 90.39 % macro R",
             "learning curve (office)": "F 66.68 % at 10 scenes -> 89.61 % at 1000, saturating near 1000",
             "UMA-offices Table 3 (real data)": "#1 81.82, #2 90.91, #3 86.06, #4 84.85 % micro"}


def graphs(domain, feature_set, n, seed):
    """As published: the raw features (``representation="raw"``), not kbrec's ontology-shaped ones."""
    extractor = FeatureExtractor(domain, feature_set, representation="raw")
    return extractor.transform(SceneGenerator(domain, random_state=seed).sample(n))


def score(domain, train_graphs, test_graphs):
    start = time.perf_counter()
    # the published training: one joint pseudo-likelihood fit, fixed regularisation, no calibration
    model = CRFRecognizer(training="joint", calibrate=False, random_state=0).fit(train_graphs)
    fit = time.perf_counter() - start
    start = time.perf_counter()
    predicted = model.predict(test_graphs)
    infer = time.perf_counter() - start
    return evaluate_labels(test_graphs.labels, predicted, domain.class_names), fit, infer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer sizes and seeds (a smoke run)")
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    sizes = [10, 50, 250, 1000] if args.quick else [10, 25, 50, 100, 250, 500, 1000, 1500]
    seeds = [0] if args.quick else [0, 1, 2]
    n_test = 300 if args.quick else 1000
    results: dict[str, dict] = {}
    jobs = [(d, fs) for d in ("office", "home", "tabletop") for fs in load_domain(d).feature_sets]
    bar = tqdm(total=len(jobs) + 3 * len(sizes) * len(seeds), desc="experiments", file=sys.stderr)
    for name in ("office", "home", "tabletop"):
        domain = load_domain(name)
        default = domain.feature_set()
        start = time.perf_counter()
        SceneGenerator(domain, random_state=0).sample(1500)
        gen_1500 = time.perf_counter() - start
        row: dict = {"classes": len(domain.class_names), "generation_1500_s": gen_1500, "configurations": {}}
        test_by_set = {}
        for fs in domain.feature_sets:
            test = graphs(domain, fs.iri, n_test, seed=1000)
            train = graphs(domain, fs.iri, 1000, seed=0)
            report, fit, infer = score(domain, train, test)
            test_by_set[fs.iri] = test
            row["configurations"][fs.notation] = {
                "features": [domain.feature(f).notation for f in fs.features], "micro": report.micro_precision,
                "macro_precision": report.macro_precision, "macro_recall": report.macro_recall,
                "f_measure": report.f_measure, "train_1000_s": fit, "inference_per_scene_ms": 1000 * infer / n_test}
            if fs.iri == default.iri:
                write_plots(report, OUT / f"tmp_{name}", title=f"{name}, trained on 1000 synthetic scenes, feature set {fs.notation}")
                (OUT / f"tmp_{name}" / "confusion.png").replace(OUT / f"confusion_{name}.png")
                for leftover in (OUT / f"tmp_{name}").iterdir():
                    leftover.unlink()
                (OUT / f"tmp_{name}").rmdir()
            bar.update(1)
        curve = []
        for n in sizes:
            fs_values = []
            for seed in seeds:
                report, fit, _ = score(domain, graphs(domain, default.iri, n, seed=seed + 1), test_by_set[default.iri])
                fs_values.append(report.f_measure)
                bar.update(1)
            curve.append({"n": n, "f_mean": float(np.mean(fs_values)), "f_std": float(np.std(fs_values))})
        row["learning_curve"] = curve
        fig, ax = plt.subplots(figsize=(6, 4))
        ns = [c["n"] for c in curve]
        mean = np.array([c["f_mean"] for c in curve]) * 100
        std = np.array([c["f_std"] for c in curve]) * 100
        ax.errorbar(ns, mean, yerr=std, marker="o", capsize=3)
        ax.set_xscale("log")
        ax.set_xlabel("synthetic training scenes")
        ax.set_ylabel("F-measure (%)")
        ax.set_title(f"{name}: learning curve, feature set {default.notation}, test on {n_test} synthetic scenes")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(OUT / f"learning_curve_{name}.png", dpi=110)
        plt.close(fig)
        results[name] = row
    bar.close()
    (OUT / "results.json").write_text(json.dumps({"published": PUBLISHED, "domains": results}, indent=2))
    (OUT / "results.md").write_text(markdown(results, n_test, seeds))
    print(markdown(results, n_test, seeds))


def markdown(results: dict, n_test: int, seeds: list[int]) -> str:
    lines = [f"Synthetic test sets of {n_test} scenes, disjoint from training (different seeds). Micro = micro precision = "
             "micro recall; F = harmonic mean of macro precision and recall.", "",
             "| domain | feature set | features | micro | macro P | macro R | F | train 1000 scenes | inference per scene |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, row in results.items():
        for notation, c in row["configurations"].items():
            lines.append(f"| {name} | {notation} | {', '.join(c['features'])} | {100 * c['micro']:.2f} % | {100 * c['macro_precision']:.2f} % | "
                         f"{100 * c['macro_recall']:.2f} % | {100 * c['f_measure']:.2f} % | {c['train_1000_s']:.2f} s | "
                         f"{c['inference_per_scene_ms']:.3f} ms |")
    lines += ["", f"Learning curves (F-measure, mean ± std over {len(seeds)} training seeds, default feature set):", "",
              "| domain | " + " | ".join(str(c["n"]) for c in next(iter(results.values()))["learning_curve"]) + " |",
              "|---|" + "---|" * len(next(iter(results.values()))["learning_curve"])]
    for name, row in results.items():
        lines.append(f"| {name} | " + " | ".join(f"{100 * c['f_mean']:.1f} ± {100 * c['f_std']:.1f}" for c in row["learning_curve"]) + " |")
    lines += ["", "Generation of 1500 scenes: " + ", ".join(f"{n} {r['generation_1500_s']:.3f} s" for n, r in results.items()), ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
