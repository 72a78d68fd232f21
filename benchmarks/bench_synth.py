"""Benchmark: synthetic scene generation with geometry and all features (issue 3).

Targets: 1500 office scenes in <= 0.11 s median (the published generator's time for 1500 samples); 100,000 scenes in
<= 10 s and <= 2 GB peak, growing linearly with N.

    .venv/bin/python benchmarks/bench_synth.py [--repeats 7] [--quick]
"""

from __future__ import annotations

import argparse

from _common import median_seconds, run_child

from kbrec import load_domain
from kbrec.features import FeatureExtractor
from kbrec.synth import SceneGenerator

SCALING = """
import time
from kbrec import load_domain
from kbrec.features import FeatureExtractor
from kbrec.synth import SceneGenerator
domain = load_domain("{domain}")
fx = FeatureExtractor(domain)
start = time.perf_counter()
kept = [fx.transform(batch) for batch in SceneGenerator(domain, random_state=0).iter_blocks({n})]
print(time.perf_counter() - start)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--quick", action="store_true", help="skip the 100,000-scene run")
    args = parser.parse_args()

    print(f"1500 scenes, generation + context edges + all features of the default set, median of {args.repeats}")
    for name in ("office", "home", "tabletop"):
        domain = load_domain(name)
        fx = FeatureExtractor(domain)
        gen = SceneGenerator(domain, random_state=0)
        seconds = median_seconds(lambda: fx.transform(gen.sample(1500)), args.repeats)
        target = "  (target <= 0.110 s)" if name == "office" else ""
        print(f"  {name:<9} {seconds:7.3f} s{target}")

    print("office, scaling (fresh process each; features kept, scenes streamed in blocks of 10,000)")
    sizes = (1_000, 10_000) if args.quick else (1_000, 10_000, 100_000)
    base = None
    for n in sizes:
        seconds, peak = run_child(SCALING.format(domain="office", n=n))
        base = base or seconds / n
        print(f"  N={n:>7,}  {seconds:6.2f} s  {seconds / n * 1e6:6.1f} us/scene  peak {peak:6.0f} MB")


if __name__ == "__main__":
    main()
