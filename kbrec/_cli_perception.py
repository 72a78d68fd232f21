"""The perception subcommands of ``kbrec``: render, segment and recognize (registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from kbrec._cli_common import EXIT_OK, recognition_inputs
from kbrec._cli_store import add_store_options
from kbrec._errors import KbrecError

__all__ = ["add_perception_commands", "train_points"]



def _load_cloud(args: argparse.Namespace) -> Any:
    from kbrec.perception import read_cloud, read_rgbd

    if getattr(args, "intrinsics", None):
        return read_rgbd(args.cloud, args.intrinsics, color=args.color, depth_scale=args.depth_scale)
    return read_cloud(args.cloud)


def _transform(path: str | None) -> np.ndarray | None:
    from kbrec.perception import CloudError

    if path is None:
        return None
    try:
        t = np.load(path) if path.endswith(".npy") else np.asarray(json.loads(Path(path).read_text(encoding="utf-8")), float)
    except (OSError, ValueError) as exc:
        raise CloudError(f"{path}: cannot read the transform ({exc}); give a JSON 4x4 list of rows or a .npy file") from None
    if t.shape != (4, 4) or not np.isfinite(t).all():
        raise CloudError(f"{path}: the transform must be a finite 4x4 matrix (rows), got shape {t.shape}")
    return t


def _params(args: argparse.Namespace, domain: Any) -> Any:
    from kbrec.perception import default_params

    overrides = {"voxel_size": args.voxel_size, "ransac_distance": args.ransac_distance, "cluster_eps": args.cluster_eps,
                 "min_points": args.min_points, "color_threshold": args.color_threshold, "scale": args.scale,
                 "up": tuple(args.up) if args.up else None, "level": "none" if args.no_level else None,
                 "min_size": args.min_size, "max_tilt": args.max_tilt, "split_concave": args.split_concave}
    return default_params(domain, mode=args.mode, **overrides)


def _add_cloud_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("input", "a point cloud file (.ply .pcd .xyz .xyzrgb), or a depth image with --intrinsics")
    g.add_argument("--intrinsics", metavar="JSON", help="CLOUD is a depth image: camera intrinsics file with fx, fy, cx, cy")
    g.add_argument("--color", metavar="IMAGE", help="RGB image registered to the depth image")
    g.add_argument("--depth-scale", type=float, default=1000.0, help="depth pixel units per metre (default: 1000, millimetres)")
    g = p.add_argument_group("frame", "by default the floor is found and becomes z = 0 with z up")
    g.add_argument("--transform", metavar="FILE", help="sensor-to-world 4x4 matrix (JSON rows or .npy) instead of finding the floor")
    g.add_argument("--no-level", action="store_true", help="the cloud is levelled already (z up, floor at z = 0)")
    g.add_argument("--up", type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="rough up direction of the input (0 -1 0 for a camera frame, 0 0 -1 for a camera looking down)")
    g.add_argument("--max-tilt", type=float, metavar="DEGREES",
                   help="how far the floor's (or support's) normal may be from --up (default: 60)")
    g.add_argument("--scale", type=float, help="multiply coordinates first (0.001 for millimetres)")
    g = p.add_argument_group("segmentation", "override the domain's defaults (see the README's perception section)")
    g.add_argument("--mode", choices=["patches", "objects", "tabletop"], help="default: from the domain")
    g.add_argument("--voxel-size", type=float, help="down-sampling grid, metres")
    g.add_argument("--ransac-distance", type=float, help="plane inlier distance, metres")
    g.add_argument("--cluster-eps", type=float, help="clustering neighbour distance, metres")
    g.add_argument("--min-points", type=int, help="smallest segment, points after down-sampling")
    g.add_argument("--color-threshold", type=float, help="hue difference that separates touching objects (0 = off)")
    g.add_argument("--min-size", type=float, metavar="METRES",
                   help="smallest segment's largest extent (default: the domain's smallest object)")
    g.add_argument("--split-concave", action=argparse.BooleanOptionalAction, default=None,
                   help="objects mode: split clusters where convex parts meet at a concave crease, e.g. a laptop "
                        "beside a box (default: the domain's kbrec:splitConcaveParts; home says yes)")
    p.add_argument("--plot", metavar="PNG", help="also draw the segmentation: the colour image beside the segments")


# ---------------------------------------------------------------- render
def _cmd_render(args: argparse.Namespace) -> int:
    from kbrec.domain import load_domain
    from kbrec.perception import render_scene, scene_camera, write_cloud
    from kbrec.scenes import make_header, write_scenes
    from kbrec.synth import SceneGenerator

    domain = load_domain(args.ontology)
    batch = SceneGenerator(domain, random_state=args.seed).sample(args.scene + 1).scene(args.scene)
    camera = scene_camera(batch, 0, azimuth=np.radians(args.azimuth))
    frame = render_scene(batch, domain, camera, noise=args.noise, colors=not args.no_color, random_state=args.seed)
    write_cloud(args.output, frame.cloud)
    if args.truth:
        write_scenes(args.truth, [batch], make_header(domain.ontology_iri or domain.name, domain.class_names,
                                                      source=f"kbrec render (seed {args.seed})", seed=args.seed))
    seen = int((frame.visible_points > 0).sum())
    print(f"{args.output}: {len(frame.cloud)} points of scene {args.scene} (seed {args.seed}) from "
          f"({', '.join(f'{c:.2f}' for c in camera.position)}); {seen} of {batch.n_nodes} objects in view")
    if args.truth:
        print(f"  ground truth: {args.truth} (the PLY's 'truth' property is each point's object index)")
    return EXIT_OK


# ---------------------------------------------------------------- segment
def _cmd_segment(args: argparse.Namespace) -> int:
    from kbrec.domain import load_domain
    from kbrec.perception import match_truth, segment
    from kbrec.scenes import make_header, write_scene_dicts

    domain = load_domain(args.domain)
    params = _params(args, domain)
    cloud = _load_cloud(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        seg = segment(cloud, params, transform=_transform(args.transform), measured=domain.measured_quantities,
                      scene_id=Path(args.cloud).stem, class_names=domain.class_names, keep_small=True)
    for w in caught:
        print(f"kbrec segment: warning: {w.message}", file=sys.stderr)
    write_scene_dicts(args.output, seg.scene_dicts(), make_header(domain.ontology_iri or domain.name, domain.class_names,
                                                                  source=f"kbrec segment {args.cloud}"))
    for note in seg.notes:
        print(f"kbrec segment: {note}", file=sys.stderr)
    support = " and a support surface" if seg.scene.supports.present[0] else ""
    cut = f", {int(seg.truncated.sum())} of them cut by the image border" if seg.truncated.any() else ""
    if seg.undersized.any():
        cut += f", {int(seg.undersized.sum())} smaller than the domain's smallest object"
    if seg.off_support.any():
        cut += f", {int(seg.off_support.sum())} with no support in view"
    voxel = params.support_voxel_size if seg.off_support.any() else params.voxel_size  # no table: its coarse grid
    print(f"{args.output}: {seg.n_segments} primitives ({params.mode}{cut}){support} from {len(cloud)} points "
          f"({len(seg.cloud)} after {voxel} m down-sampling) in {seg.seconds:.3f} s")
    if args.plot:
        from kbrec.perception import plot_segmentation

        plot_segmentation(args.plot, cloud, seg, scale=params.scale, title=f"{Path(args.cloud).name} ({params.mode})")
        print(f"  picture: {args.plot}")
    if cloud.truth is not None:
        visible = np.bincount(cloud.truth[cloud.truth >= 0], minlength=int(cloud.truth.max(initial=-1)) + 1)
        q = match_truth(seg, visible)
        found, total = q.recovered(200)
        print(f"  against the cloud's ground truth: {found} of {total} objects with >= 200 points recovered as one "
              f"primitive (IoU >= 0.5); {q.spurious_segments} segments match no object")
    return EXIT_OK


# ---------------------------------------------------------------- recognize
def _cmd_recognize(args: argparse.Namespace) -> int:
    from kbrec._pipeline import recognize_cloud, recognize_scenes, write_recognition
    from kbrec.scenes import read_scenes


    domain, model, local, store = recognition_inputs(args, "recognize")
    if args.cloud:
        params = _params(args, domain)
        cloud = _load_cloud(args)
        result = recognize_cloud(cloud, domain, model, local=local, params=params, reject=not args.no_reject,
                                 transform=_transform(args.transform), scene_id=Path(args.cloud).stem)
        if args.plot and result.segmentation is not None:
            from kbrec.perception import plot_segmentation

            names = [domain.class_names[k] if k >= 0 else "unknown" for k in result.scene.labels]
            plot_segmentation(args.plot, cloud, result.segmentation, scale=params.scale, names=names,
                              title=f"{Path(args.cloud).name}: {Path(args.model).name}")
    else:
        batch = read_scenes(args.scenes, classes=domain.class_names, domain=domain)
        result = recognize_scenes(batch, domain, model, reject=not args.no_reject)
    if args.output:
        write_recognition(args.output, result, domain)
    for note in result.notes:
        print(f"kbrec recognize: note: {note}", file=sys.stderr)
    scenes = list(result.scene_dicts())
    if args.json:
        json.dump(scenes, sys.stdout, indent=1)
        print()
    else:
        for scene in scenes:
            unknown = sum("unknown" in obj for obj in scene["objects"])
            print(f"scene {scene['id']}: {len(scene['objects'])} objects" + (f", {unknown} unknown" if unknown else ""))
            for obj in scene["objects"]:
                cut = "  (cut by the image border)" if obj.get("truncated") else ""
                if "unknown" in obj and obj.get("undersized"):
                    print(f"  {obj['id']:<10} {'unknown':<16} smaller than any object of the domain{cut}")
                    continue
                if "unknown" in obj and obj.get("off_support"):
                    print(f"  {obj['id']:<10} {'unknown':<16} not on the domain's support (none in view){cut}")
                    continue
                if "unknown" in obj:
                    near = ", ".join(f"{c['class']} {c['atypicality']:.1f}x" for c in obj["unknown"]["closest"])
                    print(f"  {obj['id']:<10} {'unknown':<16} fits no class; closest {near} its training objects' "
                          f"spread{cut}")
                    continue
                probs = sorted(obj["probabilities"].items(), key=lambda kv: -kv[1])
                runner = f", then {probs[1][0]} {probs[1][1]:.2f}" if len(probs) > 1 else ""
                print(f"  {obj['id']:<10} {obj.get('label', '?'):<16} p={probs[0][1]:.2f}{runner}{cut}")
    if args.output:
        print(f"  written to {args.output}", file=sys.stderr)
    if store is not None:  # after the results are out: a failed write-back loses none of them
        from kbrec._pipeline import recognition_anchors
        from kbrec.writeback import WriteContext

        try:
            written = store.write(recognition_anchors(result), domain,
                                  WriteContext(robot=args.robot, model=Path(args.model).name),
                                  # one support individual per write: several scenes' tables are not one table
                                  support=result.scene.supports if result.scene.n_scenes == 1 else None,
                                  verify=args.verify)
            store.add_ontology(domain)  # the shipped questions read their rules (defined classes) from it
        except (KbrecError, ValueError) as exc:
            raise KbrecError(f"{exc}\n  (the recognition above is complete; nothing was written to "
                             f"{args.store})") from None
        checked = ", read back and counted" if args.verify else ""
        print(f"kbrec recognize: wrote {written.anchors} objects into {args.store} (graph {written.graph}{checked})",
              file=sys.stderr)
    return EXIT_OK


def train_points(args: argparse.Namespace, domain: Any) -> int:
    """``kbrec train ONTOLOGY --recognizer points``: render, segment and fit the point recogniser."""
    from tqdm import tqdm

    from kbrec.perception import default_params, train_point_recognizer

    with tqdm(total=args.n * args.views, desc="rendering and segmenting", unit="frame", disable=None, file=sys.stderr) as bar:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model, report = train_point_recognizer(domain, n_scenes=args.n, views=args.views, random_state=args.seed,
                                                   progress=bar.update)
    for w in caught:
        if issubclass(w.category, UserWarning):
            print(f"kbrec train: warning: {w.message}", file=sys.stderr)
    path = model.save(args.output, domain=domain, segmentation=default_params(domain))
    print(report.format())
    print(f"  calibration temperature {model.temperature_:.2f}; model written to {path}")
    return EXIT_OK


def train_with_confidences(args: argparse.Namespace, domain: Any) -> int:
    """``kbrec train ONTOLOGY --local POINTS.npz``: a CRF that uses the point recogniser's confidences (Eq. 6).

    The point recogniser is run on ``--bank-scenes`` rendered synthetic frames; what it said about each object,
    and how much of the object its segment showed, is the observation bank. Every synthetic training object is
    then "perceived" through the bank (a partial-view box and a confidence vector of its class), so the CRF learns
    how far to trust both, as the world model uses it.
    """
    import time

    from tqdm import tqdm

    from kbrec.anchoring import ObservationBank, train_crf
    from kbrec.features import FeatureExtractor
    from kbrec.perception import PointCloudRecognizer, rendered_objects

    local = PointCloudRecognizer.load(args.local, domain=domain)
    start = time.perf_counter()
    with tqdm(total=args.bank_scenes * 2, desc="rendering the confidence bank", unit="frame", disable=None,
              file=sys.stderr) as bar:
        held = rendered_objects(domain, args.bank_scenes, views=2, random_state=args.seed + 1, progress=bar.update)
    bank = ObservationBank.from_rendered(domain.class_names, local.predict_proba(held.graphs), held)
    bank_s = time.perf_counter() - start
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = train_crf(domain, n_scenes=args.n, bank=bank, random_state=args.seed, confidence="log",
                          feature_set=args.features)
    for w in caught:
        if issubclass(w.category, UserWarning):
            print(f"kbrec train: warning: {w.message}", file=sys.stderr)
    feature_set = FeatureExtractor(domain, args.features).feature_set
    path = model.save(args.output, domain=domain, feature_set=feature_set.notation)
    print(f"trained a CRF with local confidences on {args.n} synthetic scenes of {domain.name} (seed {args.seed}), "
          f"perceived through {args.local}")
    print(f"  confidence bank: {len(bank.labels)} rendered objects from {args.bank_scenes * 2} frames in {bank_s:.1f} s; "
          f"fit {time.perf_counter() - start:.1f} s")
    print(f"  model written to {path}; use it with kbrec recognize {path} --cloud CLOUD --local {args.local}")
    return EXIT_OK


def add_perception_commands(sub: argparse._SubParsersAction) -> None:
    """Register render, segment and recognize."""
    raw = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("render", help="render a synthetic scene into a labelled point cloud (PLY), as a depth camera sees it",
                       formatter_class=raw,
                       description="Sample synthetic scenes from an ontology and ray-cast one of them with a 640x480 depth camera\n"
                                   "(58 degree field of view, depth noise growing with distance, colours per object). The PLY keeps\n"
                                   "each point's object index as a 'truth' property; --truth writes the scene itself.",
                       epilog="examples:\n  kbrec render tabletop -o table.ply --truth table.jsonl\n"
                              "  kbrec render office --seed 3 --azimuth 90 -o office.ply")
    p.add_argument("ontology", metavar="ONTOLOGY", help="ontology file or shipped domain name")
    p.add_argument("-o", "--output", required=True, help="PLY file to write")
    p.add_argument("--truth", metavar="FILE", help="also write the rendered scene (ground truth) as a scene file")
    p.add_argument("--seed", type=int, default=0, help="random seed of the scene and the sensor noise (default: 0)")
    p.add_argument("--scene", type=int, default=0, help="which of the seed's scenes (default: 0)")
    p.add_argument("--azimuth", type=float, default=0.0, help="direction the camera looks from, degrees (default: 0)")
    p.add_argument("--noise", type=float, default=1.0, help="depth-noise factor, 0 for exact depths (default: 1)")
    p.add_argument("--no-color", action="store_true", help="no RGB")
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("segment", help="segment a point cloud or depth image into primitives (a scene file)", formatter_class=raw,
                       description="Turn a point cloud into the primitives kbrec's features read: planar patches (office), boxes\n"
                                   "(home) or the objects on a table plus the table top (tabletop). The cloud is down-sampled,\n"
                                   "levelled on its floor and segmented with the domain's defaults, which the options override.",
                       epilog="examples:\n  kbrec segment table.ply --domain tabletop -o segments.jsonl\n"
                              "  kbrec segment frame.png --intrinsics k.json --color rgb.png --up 0 -1 0 --domain home -o s.jsonl\n"
                              "  kbrec segment scan.ply --domain office --scale 0.001 --voxel-size 0.05 -o s.jsonl")
    p.add_argument("cloud", metavar="CLOUD", help="point cloud file, or depth image with --intrinsics")
    p.add_argument("--domain", default="tabletop", metavar="ONTOLOGY", help="domain whose defaults and measured features apply (default: tabletop)")
    p.add_argument("-o", "--output", required=True, help="scene file to write")
    _add_cloud_options(p)
    p.set_defaults(func=_cmd_segment)

    p = sub.add_parser("recognize", help="recognise the objects of a point cloud or of a scene file with a trained model",
                       formatter_class=raw,
                       description="Segment a cloud (or read a scene file of boxes and patches, e.g. from your own detector,\n"
                                   "with optional 'confidence' vectors), compute the model's features and recognise every object.\n"
                                   "MODEL is a CRF or local model (kbrec train), or a point recogniser (kbrec train --recognizer\n"
                                   "points) for local-only results; --local adds a point recogniser's confidences for the CRF.",
                       epilog="examples:\n  kbrec recognize tabletop.npz --cloud table.ply --local points.npz -o recognised.jsonl\n"
                              "  kbrec recognize points.npz --cloud table.ply\n"
                              "  kbrec recognize office.npz --scenes my-detections.jsonl --json")
    p.add_argument("model", metavar="MODEL", help="model file (.npz)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--cloud", metavar="CLOUD", help="point cloud file, or depth image with --intrinsics")
    src.add_argument("--scenes", metavar="FILE", help="scene file of objects with geometry (and confidences)")
    p.add_argument("--local", metavar="POINTS", help="point recogniser model whose confidences the CRF uses")
    p.add_argument("--ontology", metavar="ONTOLOGY", help="ontology, when the model's is not a shipped domain")
    p.add_argument("-o", "--output", help="write the recognised scenes (labels + probabilities) as a scene file")
    p.add_argument("--json", action="store_true", help="print the recognised scenes as JSON")
    add_store_options(p, verify=True, help="also write the recognised objects back into this store (a directory, or "
                      "a SPARQL 1.1 server's URL)")
    p.add_argument("--robot", default="robot", help="the robot's name: its named graph in the store (default: robot)")
    p.add_argument("--no-reject", action="store_true",
                   help="give every object its most probable class, also those that fit no class (default: such "
                        "objects are 'unknown', with their closest classes)")
    _add_cloud_options(p)
    p.set_defaults(func=_cmd_recognize)
