"""``kbrec demo``: the whole story on one domain, on the embedded store, with nothing to download.

Tabletop (the default): know the ontology; train everything from it; drive the waiter robot around a table it has
never seen (rendered frames, segmentation, local confidences, anchoring, joint recognition); write the recognised
table back, reason over it, and ask which place settings are incomplete and what they lack, in SPARQL and in Python;
write a report directory. Office and home tell the same story without the robot's anchoring (frames of new rooms
are segmented and recognised one by one) and without place settings.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from kbrec._atomic import atomic_write
from kbrec._errors import ConvergenceWarning, KbrecError, ReasonerUnavailableWarning
from kbrec._resources import ontologies_dir
from kbrec.domain import DomainModel, describe

__all__ = ["run_demo", "REPORT_SCHEMA", "incomplete_place_settings"]

REPORT_SCHEMA = Path(__file__).with_name("demo-report.schema.json")
"""JSON Schema of the report's ``report.json``."""

QUESTION = "incomplete-place-settings.rq"
"""The waiter's question among the shipped queries (``ontologies/queries``); it reads its rule from the ontology."""

_MEMBERS = "SELECT ?a WHERE { GRAPH ?inferred { ?a a ?cls } } ORDER BY ?a"
"""The members of a class that the reasoner's entailments (``?inferred``) give."""


def run_demo(domain: str = "tabletop", *, report: str | Path = "demo-report", reasoner: str = "auto", stops: int = 8,
             quick: bool = False, out: Callable[[str], None] = print) -> int:
    """Run the story for ``domain`` and write the report into ``report``; returns the exit code.

    ``quick`` trains on fewer rendered frames and scenes (the end-to-end test's shortened demo).
    """
    from kbrec.validation import validate

    folder = Path(report)
    if folder.exists() and not folder.is_dir():
        raise KbrecError(f"{folder}: exists and is not a folder; give --report a folder for the demo's files")
    folder.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    out(f"[1/5] What the {domain} ontology knows")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ReasonerUnavailableWarning)
        validation = validate(domain, reasoner=reasoner)  # type: ignore[arg-type]
    for w in caught:
        out(f"  note: {w.message}")
    out(_indent(validation.format()))
    if validation.domain is None or not validation.conforms:
        out("  the ontology has problems (above); fix them first")
        return 1
    model = validation.domain
    out(_indent(describe(model)))
    # the waiter's story needs a support to walk around and a rule over its objects (a defined class) to ask about
    story = _tabletop if model.support_class is not None and model.defined_classes else _rooms
    data = story(model, folder, reasoner=reasoner, stops=stops, quick=quick, out=out)
    data.update(format="kbrec-demo-report", domain=domain, total_seconds=round(time.perf_counter() - started, 2))
    _write_json(folder / "report.json", data)
    out(f"\nReport: {folder}/ ({', '.join(sorted(data['files']))}, report.json); "
        f"{data['total_seconds']:.0f} s in all")
    return 0


# ---------------------------------------------------------------------------------------------------- tabletop
def _tabletop(domain: DomainModel, folder: Path, *, reasoner: str, stops: int, quick: bool,
              out: Callable[[str], None]) -> dict[str, Any]:
    from kbrec.evaluation import evaluate_labels, write_plots
    from kbrec.simulation import plot_frame, tell_waiter_story, train_waiter_models
    from kbrec.writeback import WorldStore, WriteContext, export_owl

    sizes = dict(local_scenes=12, bank_scenes=4, crf_scenes=300) if quick else \
        dict(local_scenes=40, bank_scenes=12, crf_scenes=1000)
    out(f"\n[2/5] Training from the ontology alone: the point recogniser on {2 * sizes['local_scenes']} rendered "
        f"frames of synthetic tables, the matcher and the CRF on {sizes['crf_scenes']} synthetic scenes")
    models = train_waiter_models(domain, **sizes, random_state=0, progress=lambda m: out(f"  {m} ..."))
    for what, seconds in models.seconds.items():
        out(f"  {what}: {seconds:.1f} s")

    out(f"\n[3/5] The waiter robot around a table it has never seen: {stops} stops, each frame rendered, segmented, "
        "recognised locally, anchored, and recognised jointly")
    story = tell_waiter_story(domain, models, stops=stops, pictures=(0, stops // 2, stops - 1),
                              on_frame=lambda r: out("  " + r.format()))
    full, local = story.accuracy("full"), story.accuracy("local")
    out(f"  {len(story.truth)} detections of true objects: local recogniser alone {100 * local:.1f} %, "
        f"full system (CRF + anchoring + local confidences) {100 * full:.1f} %")
    out(f"  the world holds {len(story.world)} anchors for the table's {int(story.batch.node_ptr[1])} objects")

    out("\n[4/5] The recognised table in the knowledge base")
    store = WorldStore(folder / "store")
    ctx = WriteContext(world="demo", robot="waiter", model="kbrec demo (CRF + point recogniser)")
    written = store.write(story.world.anchors(), domain, ctx, support=story.world.support)
    store.add_ontology(domain)
    out(f"  wrote {written.anchors} anchors ({written.quads} statements, SHACL-checked) into {folder / 'store'} "
        f"in {written.seconds:.2f} s")
    reasoning = _reason(domain, store, ctx, reasoner, out)
    query = (ontologies_dir() / "queries" / QUESTION).read_text()
    sparql = sorted((r["plate"].rsplit("/", 1)[1], r["lacks"]) for r in store.query(query))
    python = incomplete_place_settings(story.world)
    truth = _true_incomplete_settings(story, domain, query)
    out(f"  incomplete place settings (SPARQL, {QUESTION}):")
    for plate, lacks in sparql:
        real = story.owner.get(plate, "?")
        out(f"    {plate} (true object {real}) lacks {lacks}")
    if not sparql:
        out("    none")
    out(f"  the Python API agrees: {'yes' if python == sparql else 'NO: ' + repr(python)}")
    robot_view = sorted((story.owner.get(p, ""), lacks) for p, lacks in sparql)
    agree = len(set(robot_view) & set(truth))
    out(f"  the simulation's truth: {len(truth)} gap(s) in the place settings "
        f"({', '.join(f'{p} lacks {what}' for p, what in truth) or 'none'}); the robot names {agree} of them")

    out("\n[5/5] The report")
    files = {}
    for shot in story.pictures:
        name = f"frame-{shot['index'] + 1:02d}.png"
        plot_frame(shot, folder / name)
        files[name] = "top-down picture of a frame: anchors in / out of view, context edges, labels"
    names = domain.class_names
    for which, predicted, sub in (("full", story.full, "."), ("local", story.local, "local")):
        evaluation = evaluate_labels(story.truth, predicted, names)
        title = f"{'full system' if which == 'full' else 'local recogniser alone'}: {100 * evaluation.micro_precision:.1f} %"
        for path in write_plots(evaluation, folder / sub, title=title):
            files[str(path.relative_to(folder))] = f"{which}: " + ("confusion matrix" if "confusion" in path.name
                                                                  else "per-class precision and recall")
    export_owl(store, domain, folder / "world.owl", ctx)
    files["world.owl"] = "the written-back table as an OWL ontology importing tabletop.owl (opens in Protégé)"
    files.update(_queries(folder, query))
    return {"seconds": {k: round(v, 2) for k, v in models.seconds.items()},
            "accuracy": {"local": local, "full": full, "detections": int(len(story.truth))},
            "frames": [_frame_json(r) for r in story.frames],
            "anchors": len(story.world), "objects": int(story.batch.node_ptr[1]),
            "reasoner": reasoning,
            "incomplete_place_settings": {
                "sparql": [{"anchor": p, "true_object": story.owner.get(p, ""), "lacks": what} for p, what in sparql],
                "python_agrees": python == sparql,
                "truth": [{"object": p, "lacks": what} for p, what in truth]},
            "files": files}


def incomplete_place_settings(world: Any) -> list[tuple[str, str]]:
    """The waiter's question through the Python API: (anchor id, what it lacks) for every recognised object of a
    defined class's base that misses one of the class's requirements; the same closed-world reading of the same
    rule, read from the ontology (``DomainModel.defined_classes``), as ``incomplete-place-settings.rq``.

    A requirement ``property some C`` holds when an anchor of C (or a subclass) stands in the inverse relation to the
    object, or the object in ``property`` to it, as ``world.related`` judges them (each seen from its own frame).
    Unknown anchors (``Anchor.unknown``) are of no class, as in the store.

    Raises
    ------
    KbrecError
        A requirement on a relation that kbrec cannot place (one outside ``kbrec.synth.RELATION_KINDS``).
    """
    from kbrec.synth import RELATION_KINDS, relation_kind

    domain = world.domain
    anchors = world.anchors()
    iri_of = {c.name: c.iri for c in domain.classes}
    classes = {a.id: () if a.unknown or a.class_name not in iri_of else domain.ancestors(iri_of[a.class_name])
               for a in anchors}  # an unknown object fits no class (the store types it kbrec:UnknownObject)
    related: dict[tuple[str, str], set[str]] = {}

    def near(anchor_id: str, kind: str) -> set[str]:
        if (anchor_id, kind) not in related:
            related[anchor_id, kind] = {a.id for a in world.related(anchor_id, kind)}
        return related[anchor_id, kind]

    out: set[tuple[str, str]] = set()
    for defined in domain.defined_classes:
        for need in defined.requirements:
            kind, inverse = relation_kind(need.property_iri), relation_kind(need.inverse_iri)
            if kind is None or inverse is None:
                raise KbrecError(f"<{defined.iri}> requires <{need.property_iri}> some <{need.class_iri}>, a relation "
                                 f"kbrec cannot place; use one of {', '.join(RELATION_KINDS)} (or their inverses)")
            others = {a.id for a in anchors if need.class_iri in classes[a.id]}
            for subject in (a.id for a in anchors if defined.base in classes[a.id]):
                if not (near(subject, inverse) & others or any(subject in near(o, kind) for o in sorted(others))):
                    out.add((subject, need.description))
    return sorted(out)


def _true_incomplete_settings(story: Any, domain: DomainModel, query: str) -> list[tuple[str, str]]:
    """The same question asked of the simulated table's true objects (true classes and boxes)."""
    from kbrec.writeback import WorldStore, WriteContext

    truth = WorldStore()
    truth.write(story.true_anchors(), domain, WriteContext(world="demo", robot="truth"), support=story.batch.supports)
    truth.add_ontology(domain)  # the question reads its rule from there
    return sorted((r["plate"].rsplit("/", 1)[1], r["lacks"]) for r in truth.query(query))


def _reason(domain: DomainModel, store: Any, ctx: Any, reasoner: str, out: Callable[[str], None],
            what: str = "the recognised table") -> dict[str, Any]:
    from kbrec.writeback import write_inferences

    if reasoner == "none":
        out("  reasoner: skipped (--reasoner none)")
        return {"reasoner": None, "consistent": None, "complete_place_settings": []}
    try:  # the entailments go into the store next to the world, so SPARQL sees them
        report = write_inferences(store, domain, ctx, reasoner=reasoner)  # type: ignore[arg-type]
    except KbrecError as exc:
        out(f"  reasoner: not run ({exc})")
        return {"reasoner": None, "consistent": None, "complete_place_settings": []}
    result = report.result
    settings = ""
    complete: list[str] = []
    for defined in domain.defined_classes:  # the classes it defines, which only a reasoner puts objects into
        members = sorted(r["a"].rsplit("/", 1)[1] for r in store.query(_MEMBERS, inferred=report.graph, cls=defined.iri))
        complete += members
        settings += f"; {defined.label}s it classified: {', '.join(members) or 'none'}"
    out(f"  {result.reasoner}: domain ontology + {what} {'consistent' if result.consistent else 'INCONSISTENT'} "
        f"({result.seconds:.1f} s){settings}")
    if result.consistent:
        out(f"  entailments written next to the world: {report.types} types, {report.relations} relations "
            f"(graph {report.graph.removeprefix('https://w3id.org/kbrec/world/')})")
    return {"reasoner": result.reasoner, "consistent": result.consistent, "complete_place_settings": complete}


# ---------------------------------------------------------------------------------------------------- office, home
VIEWS = 4
"""Viewpoints tried per room in the office and home demos."""
IN_VIEW_POINTS = 200
"""Returns an object must give to count as in view (the segmentation benchmark's threshold)."""


def _rooms(domain: DomainModel, folder: Path, *, reasoner: str, stops: int, quick: bool,
           out: Callable[[str], None]) -> dict[str, Any]:
    from kbrec.anchoring import train_crf
    from kbrec.evaluation import evaluate_labels, write_plots
    from kbrec.perception import label_segments, match_truth, render_scene, scene_camera
    from kbrec.synth import SceneGenerator
    from kbrec._pipeline import recognition_anchors, recognize_cloud
    from kbrec.writeback import WorldStore, WriteContext, export_owl

    n_scenes = 300 if quick else 1500
    out(f"\n[2/5] Training the CRF on {n_scenes} synthetic scenes generated from the ontology")
    start = time.perf_counter()
    model = train_crf(domain, n_scenes=n_scenes, random_state=0)
    train_s = time.perf_counter() - start
    out(f"  {train_s:.1f} s")
    frames = max(1, min(stops, 4 if quick else 6))
    out(f"\n[3/5] {frames} new synthetic rooms, each rendered as a depth frame, segmented and recognised; each seen "
        f"from the best of {VIEWS} viewpoints around it (the one with the most objects in view)")
    batch = SceneGenerator(domain, random_state=101).sample(frames)
    store = WorldStore(folder / "store")
    truth, predicted, records, files = [], [], [], {}
    written, best = 0, None
    for k in range(frames):
        views = [render_scene(batch, domain, scene_camera(batch, k, azimuth=0.7 * k + 2 * np.pi * v / VIEWS),
                              scene=k, random_state=k) for v in range(VIEWS)]
        frame = max(views, key=lambda f: int((f.visible_points >= IN_VIEW_POINTS).sum()))  # a synthetic room's
        # objects lie anywhere, walls included: from a fixed side the camera often sees one wall's back
        with warnings.catch_warnings(record=True) as caught:  # said in the room's line instead
            warnings.simplefilter("always", ConvergenceWarning)
            seen, pose = frame.sensor_view()  # the camera's frame and its pose, as the robot's sensor gives them
            recognition = recognize_cloud(seen, domain, model, transform=pose)
        unconverged = any(issubclass(w.category, ConvergenceWarning) for w in caught)
        quality = match_truth(recognition.segmentation, frame.visible_points)
        labels = label_segments(recognition.segmentation, quality, batch, k).labels
        scored = labels >= 0
        truth += labels[scored].tolist()
        predicted += recognition.scene.labels[scored].tolist()
        found = recognition.scene.labels
        counts = np.bincount(found[found >= 0], minlength=len(domain.class_names)) if scored.size else []
        seen = ", ".join([f"{n} {c}" for c, n in zip(domain.class_names, counts) if n]
                         + ([f"{int((found < 0).sum())} unknown"] if (found < 0).any() else [])) or "nothing"
        right = int((recognition.scene.labels[scored] == labels[scored]).sum())
        out(f"  room {k + 1}: {len(frame.cloud)} points -> {recognition.scene.n_nodes} primitives: {seen}; "
            f"{right} of {int(scored.sum())} matched primitives right"
            + ("; belief propagation did not converge here, so the marginals are approximate" if unconverged else ""))
        records.append({"index": k, "points": len(frame.cloud), "primitives": int(recognition.scene.n_nodes),
                        "scored": int(scored.sum()), "correct": right})
        if best is None or recognition.scene.n_nodes > best[1].scene.n_nodes:
            best = (k, recognition)
        report = store.write(recognition_anchors(recognition), domain, WriteContext(world="demo", robot=f"room{k + 1}"))
        written += report.anchors
    k, recognition = best
    _room_picture(recognition, domain, folder / "room.png", title=f"room {k + 1}")
    files["room.png"] = f"room {k + 1} (the one with the most primitives) from above, by recognised class"
    accuracy = float(np.mean(np.array(truth) == np.array(predicted))) if truth else float("nan")
    out(f"  {len(truth)} primitives that match a true object: {100 * accuracy:.1f} % recognised right")

    out("\n[4/5] The recognised rooms in the knowledge base")
    store.add_ontology(domain)
    query = _per_class_query(domain)
    rows = store.query(query, namespace=domain.classes[0].iri.rsplit("#", 1)[0] + "#")  # a literal, bound
    out(f"  {written} recognised objects written into {folder / 'store'}; per class (SPARQL, subclasses included):")
    for r in rows:
        out(f"    {r['cls'].rsplit('#', 1)[1]:<16} {r['n']}")
    reasoning = _reason(domain, store, WriteContext(world="demo", robot="room1"), reasoner, out, "the first room's objects")

    out("\n[5/5] The report")
    evaluation = evaluate_labels(np.array(truth, np.int64), np.array(predicted, np.int64), domain.class_names)
    for path in write_plots(evaluation, folder, title=f"{domain.name}: {100 * evaluation.micro_precision:.1f} %"):
        files[path.name] = "confusion matrix" if "confusion" in path.name else "per-class precision and recall"
    export_owl(store, domain, folder / "world.owl", WriteContext(world="demo", robot="room1"))
    files["world.owl"] = "the first room's recognised objects as an OWL ontology importing the domain ontology"
    files.update(_queries(folder, query, name="objects-per-class.rq"))
    return {"seconds": {"CRF": round(train_s, 2)},
            "accuracy": {"full": accuracy, "detections": len(truth)},
            "frames": records, "anchors": written, "objects": int(batch.n_nodes), "reasoner": reasoning,
            "files": files}


def _room_picture(recognition: Any, domain: DomainModel, path: Path, *, title: str) -> None:
    """Top-down scatter of a segmented room, coloured by the recognised class of each primitive."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seg = recognition.segmentation
    points, segment = seg.cloud.points, seg.segment_of
    labels = recognition.scene.labels
    fig, ax = plt.subplots(figsize=(8, 7), dpi=100)
    ax.scatter(points[segment < 0, 0], points[segment < 0, 1], s=0.3, color="#dddddd", rasterized=True)
    colours = plt.get_cmap("tab20")
    for k, name in enumerate(domain.class_names):
        mine = np.isin(segment, np.flatnonzero(labels == k))
        if mine.any():
            ax.scatter(points[mine, 0], points[mine, 1], s=0.5, color=colours(k % 20), label=name, rasterized=True)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{domain.name}, {title}: primitives by recognised class (grey: in no primitive)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), markerscale=12, fontsize=8)
    fig.tight_layout()
    with atomic_write(path, "wb") as f:
        fig.savefig(f, format="png")
    plt.close(fig)


def _per_class_query(domain: DomainModel) -> str:
    """Objects per class of the domain; bind ``namespace`` (the domain's class namespace) when running it."""
    return ("PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#>\n"
            "PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>\n"
            "# How many recognised objects of each class of the domain (subclasses included)?\n"
            "SELECT ?cls (COUNT(DISTINCT ?a) AS ?n) WHERE {\n"
            "  ?a a kbrec:Anchor , ?type . ?type rdfs:subClassOf* ?cls .\n"
            "  FILTER(STRSTARTS(STR(?cls), STR(?namespace)))\n"
            "} GROUP BY ?cls ORDER BY DESC(?n) ?cls")


# ---------------------------------------------------------------------------------------------------- files
def _queries(folder: Path, query: str, name: str = QUESTION) -> dict[str, str]:
    (folder / "queries").mkdir(exist_ok=True)
    with atomic_write(folder / "queries" / name, "w") as f:
        f.write(query)
    return {f"queries/{name}": "the SPARQL query the demo asked (kbrec query --store STORE FILE.rq)"}


def _frame_json(record: Any) -> dict[str, Any]:
    return {"index": record.index, "detections": record.detections, "context": record.context,
            "anchors": record.anchors, "new": record.new, "retired": record.retired,
            "recognised": [{"anchor": a, "class": c, "probability": p} for a, c, p in record.recognised]}


def _write_json(path: Path, data: dict[str, Any]) -> None:
    import jsonschema

    clean = _plain(data)
    jsonschema.validate(clean, json.loads(REPORT_SCHEMA.read_text()))
    with atomic_write(path, "w") as f:
        json.dump(clean, f, indent=2)


def _plain(value: Any) -> Any:
    """JSON-ready: NumPy numbers as Python ones, NaN and infinities as null, tuples as lists."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def _indent(text: str) -> str:
    return "\n".join("  " + line for line in text.splitlines())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_demo())
