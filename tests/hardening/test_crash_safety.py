"""Crash safety of file writes: a writer SIGKILLed at random moments leaves each target absent, the old complete
version or the new complete version, never a torn file. Covers model files (CRF, point recogniser, anchoring
matcher, observation bank) and scene files, all written through kbrec._atomic.atomic_write."""

from __future__ import annotations

import os
import random
import signal
import stat
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from kbrec._atomic import atomic_write
from kbrec.anchoring import AnchorMatcher, ObservationBank
from kbrec.perception import DESCRIPTOR_NAMES, PointCloudRecognizer, descriptor_graphs
from kbrec.recognizers import CRFRecognizer
from kbrec.scenes import make_header, read_scenes, write_scene_dicts, write_scenes
from tests.recognizers.conftest import random_graphs

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

TARGETS = {"crf": "crf.npz", "points": "points.npz", "matcher": "matcher.npz", "bank": "bank.npz", "scenes": "scenes.jsonl"}
LOADERS = {"crf": CRFRecognizer.load, "points": PointCloudRecognizer.load, "matcher": AnchorMatcher.load,
           "bank": ObservationBank.load, "scenes": read_scenes}

# The writer: builds two versions (A, B) of every file, saves reference copies, then on each line of stdin forks a
# child that writes A, B, A, B ... over the targets until it is killed. Forking a warm process keeps the test fast;
# each child is its own process, SIGKILLed by the test mid-write.
WRITER = textwrap.dedent('''
    import json, os, sys, warnings
    from pathlib import Path
    import numpy as np
    from kbrec.anchoring import AnchorMatcher, ObservationBank
    from kbrec.perception import DESCRIPTOR_NAMES, PointCloudRecognizer, descriptor_graphs
    from kbrec.recognizers import CRFRecognizer
    from kbrec.scenes import make_header, write_scene_dicts
    from tests.recognizers.conftest import random_graphs

    work = Path(sys.argv[1])
    warnings.simplefilter("ignore")

    def version(seed):
        rng = np.random.default_rng(seed)
        graphs = random_graphs(rng, 8, 5, 6, 3, labels=rng.integers(0, 3, 40))
        x = rng.normal(size=(60, len(DESCRIPTOR_NAMES)))
        pairs = np.abs(rng.normal(size=(200, 3)))
        k = 9
        models = {
            "crf": CRFRecognizer(random_state=seed, max_iter=20).fit(graphs),
            "points": PointCloudRecognizer(hidden=(8,), max_iter=30, random_state=seed).fit(
                descriptor_graphs(x, rng.integers(0, 3, 60), class_names=("A", "B", "C"))),
            "matcher": AnchorMatcher(random_state=seed).fit(pairs, (pairs[:, 0] < 0.8).astype(np.int64)),
            # large, so that a kill lands inside its write
            "bank": ObservationBank(tuple("ABCDEFGHI"), rng.dirichlet(np.ones(k), 100_000), rng.integers(0, k, 100_000)),
        }
        scenes = [{"id": f"s{i}", "objects": [{"id": f"o{j}", "label": "Mug", "geometry": {"type": "box",
                   "centroid": rng.normal(size=3).round(6).tolist(), "extents": [0.1, 0.1, 0.1]}} for j in range(8)]}
                  for i in range(1500 + 500 * seed)]
        return models, scenes

    def write(targets, models, scenes, tag):
        for name, model in models.items():
            model.save(targets[name] + ".npz")
        write_scene_dicts(targets["scenes"] + ".jsonl", scenes, make_header(classes=["Mug"], source=tag))

    versions = {tag: version(seed) for tag, seed in (("A", 1), ("B", 2))}
    for tag, (models, scenes) in versions.items():
        write({n: str(work / f"ref-{tag}-{n}") for n in ("crf", "points", "matcher", "bank", "scenes")}, models, scenes, tag)
    targets = {n: str(work / n) for n in ("crf", "points", "matcher", "bank", "scenes")}
    print("ready", flush=True)
    for line in sys.stdin:
        pid = os.fork()
        if pid == 0:
            try:
                while True:
                    for tag in ("A", "B"):
                        write(targets, *versions[tag], tag)
            finally:
                os._exit(1)
        print(pid, flush=True)
        _, status = os.waitpid(pid, 0)
        print("reaped", status, flush=True)
''')


def test_killed_writers_leave_old_or_new_files(tmp_path: Path) -> None:
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, cwd=Path(__file__).resolve().parents[2])
    try:
        assert writer.stdout.readline().strip() == "ready", "the writer did not start"
        references = {name: {tag: (tmp_path / f"ref-{tag}-{file}").read_bytes() for tag in "AB"} for name, file in TARGETS.items()}
        for name, file in TARGETS.items():  # the references themselves are complete, loadable files
            for tag in "AB":
                assert LOADERS[name](tmp_path / f"ref-{tag}-{file}") is not None
        rng = random.Random(9)  # repeatable kill times
        seen: dict[str, set[str]] = {name: set() for name in TARGETS}
        for _ in range(6):
            writer.stdin.write("go\n")
            writer.stdin.flush()
            child = int(writer.stdout.readline())
            time.sleep(rng.uniform(0.1, 0.9))
            os.kill(child, signal.SIGKILL)
            assert writer.stdout.readline().startswith("reaped")
            for name, file in TARGETS.items():
                target = tmp_path / file
                if not target.exists():
                    seen[name].add("absent")
                    continue
                data = target.read_bytes()
                tag = next((t for t in "AB" if data == references[name][t]), None)
                assert tag is not None, f"{file} is neither the old nor the new complete version after a kill ({len(data)} bytes)"
                seen[name].add(tag)
        leftovers = list(tmp_path.glob(".*.tmp"))
        assert leftovers, "no kill landed inside a write (no temporary file left behind): the test did not test anything"
        assert any(len(tags - {"absent"}) == 2 for tags in seen.values()), seen  # files really were replaced meanwhile
        for name, file in TARGETS.items():  # and what is there now loads
            if (tmp_path / file).exists():
                assert LOADERS[name](tmp_path / file) is not None
    finally:
        writer.stdin.close()
        writer.wait(timeout=30)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "model.npz"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_write(target, "wb") as fh:
            fh.write(b"new, half written")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old" and not list(tmp_path.glob(".*.tmp"))


def test_atomic_files_get_the_usual_permissions(tmp_path: Path) -> None:
    """Regression: the temporary file came from tempfile.mkstemp (mode 0o600), and the rename kept that mode, so
    every model and scene file was private to its owner."""
    umask = os.umask(0o022)
    os.umask(umask)
    new = tmp_path / "new.jsonl"
    with atomic_write(new) as fh:
        fh.write("x")
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~umask
    existing = tmp_path / "existing.jsonl"
    existing.write_text("old")
    existing.chmod(0o640)
    with atomic_write(existing) as fh:
        fh.write("new")
    assert stat.S_IMODE(existing.stat().st_mode) == 0o640 and existing.read_text() == "new"


def test_every_model_and_scene_writer_goes_through_atomic_write(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each writer the kill test covers calls atomic_write (so the kill test's guarantee holds for every one of them)."""
    import kbrec._atomic
    import kbrec.recognizers.model_file as model_io
    import kbrec.scenes._write as scene_io

    calls: list[Path] = []
    real = kbrec._atomic.atomic_write

    def spy(path: Path, *args: object, **kwargs: object) -> object:
        calls.append(Path(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(model_io, "atomic_write", spy)
    monkeypatch.setattr(scene_io, "atomic_write", spy)
    rng = np.random.default_rng(0)
    graphs = random_graphs(rng, 6, 5, 6, 3, labels=rng.integers(0, 3, 30))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        CRFRecognizer(random_state=0, max_iter=10).fit(graphs).save(tmp_path / "crf")
        PointCloudRecognizer(hidden=(4,), max_iter=10, random_state=0).fit(
            descriptor_graphs(rng.normal(size=(40, len(DESCRIPTOR_NAMES))), rng.integers(0, 2, 40), class_names=("A", "B"))
        ).save(tmp_path / "points")
    AnchorMatcher(random_state=0).fit(np.abs(rng.normal(size=(60, 3))), np.arange(60) % 2).save(tmp_path / "matcher")
    ObservationBank(("A", "B"), np.full((2, 2), 0.5), np.array([0, 1])).save(tmp_path / "bank")
    write_scene_dicts(tmp_path / "s.jsonl", [{"id": "s", "objects": [{"id": "o", "geometry": {"type": "box", "centroid": [0, 0, 0],
                                                                                      "extents": [1, 1, 1]}}]}], make_header())
    write_scenes(tmp_path / "t.jsonl", [read_scenes(tmp_path / "s.jsonl")], make_header())
    assert [p.name for p in calls] == ["crf.npz", "points.npz", "matcher.npz", "bank.npz", "s.jsonl", "t.jsonl"]
