"""``kbrec replay``: a ROS 2 bag through the online world model, the anchors into an output bag and the store
(registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from kbrec._cli_common import EXIT_OK, recognition_inputs
from kbrec._cli_store import add_store_options
from kbrec._errors import KbrecError

__all__ = ["add_replay_command"]

_NOTES_SHOWN = 10
_NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?")  # a number standing alone (not part of a name)


def grouped_notes(notes: dict[str, int]) -> list[tuple[str, int]]:
    """The replay's notes with those that differ only in their numbers as one, each number given as the range it
    took ("dropped 123086 to 125027 of 307200 points ..."), with the frames of all; most frequent first."""
    groups: dict[tuple[str, ...], list[tuple[str, int]]] = {}
    for text, n in notes.items():
        groups.setdefault(tuple(_NUMBER.split(text)), []).append((text, n))
    out = []
    for pieces, members in groups.items():
        columns = zip(*[_NUMBER.findall(text) for text, _ in members])
        ranges = [lo if float(lo) == float(hi) else f"{lo} to {hi}"
                  for lo, hi in ((min(c, key=float), max(c, key=float)) for c in columns)]
        text = pieces[0] + "".join(r + rest for r, rest in zip(ranges, pieces[1:]))
        out.append((text, sum(n for _, n in members)))
    return sorted(out, key=lambda kv: (-kv[1], kv[0]))


def _cmd_replay(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from kbrec._processes import processes_for, start_server

    if processes_for(args.workers) and not args.detections_topic:  # first thing: the perception processes' server
        start_server("kbrec.ros")                                   # imports kbrec while this process does
    from kbrec.perception import retain_freed_memory
    from kbrec.ros import replay_bag

    domain, model, local, store = recognition_inputs(args, "replay")
    retain_freed_memory()  # frame after frame of large arrays: reuse their memory
    with tqdm(desc="replaying", unit="frame", disable=True if args.quiet else None, file=sys.stderr) as bar:
        def total(n: int) -> None:
            bar.total = n
            bar.refresh()

        report = replay_bag(args.bag, domain, model, local=local, output=args.output, storage=args.storage,
                            cloud_topic=args.cloud_topic, detections_topic=args.detections_topic, tf=args.tf,
                            world_frame=args.world_frame, up=tuple(args.up) if args.up else None,
                            progress=bar.update, on_total=total, workers=args.workers)
    notes = grouped_notes(report.notes)
    for text, n in notes[:_NOTES_SHOWN]:
        print(f"kbrec replay: note ({n} frame{'s' if n > 1 else ''}): {text}", file=sys.stderr)
    if len(notes) > _NOTES_SHOWN:
        print(f"kbrec replay: and {len(notes) - _NOTES_SHOWN} other notes", file=sys.stderr)
    print(report.format())
    if store is not None:  # after the results are out: a failed write-back loses none of them
        from kbrec.writeback import WriteContext

        try:
            written = store.write(list(report.anchors), domain,
                                  WriteContext(robot=args.robot, model=Path(args.model).name, epoch=report.epoch),
                                  support=report.support, verify=args.verify)
            store.add_ontology(domain)  # the shipped questions read their rules (defined classes) from it
        except (KbrecError, ValueError) as exc:
            where = f" and {report.output} is written" if report.output else ""
            raise KbrecError(f"{exc}\n  (the replay above is complete{where}; nothing was written to "
                             f"{args.store})") from None
        checked = ", read back and counted" if args.verify else ""
        print(f"kbrec replay: wrote {written.anchors} anchors into {args.store} (graph {written.graph}{checked})",
              file=sys.stderr)
    return EXIT_OK


def add_replay_command(sub: argparse._SubParsersAction) -> None:
    """Register ``kbrec replay``."""
    p = sub.add_parser("replay", help="replay a ROS 2 bag (point clouds or detections) through the online world model",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Read a rosbag2 bag (sqlite3 or MCAP; no ROS installation needed) frame by frame and run the\n"
                                   "online world model on it: each sensor_msgs/PointCloud2 is segmented (and described by the\n"
                                   "point recogniser, --local or a points MODEL), each vision_msgs/Detection3DArray taken as\n"
                                   "boxes with class hypotheses (the local confidences); the detections are anchored and\n"
                                   "recognised jointly with MODEL's CRF. The sensor's pose comes from the bag's /tf and\n"
                                   "/tf_static (--tf: the chain from the cloud's frame to map, else odom), or each cloud is\n"
                                   "levelled on its floor or support (--up: the sensor's rough up direction).\n\n"
                                   "After each frame the world's anchors go into OUT_BAG as vision_msgs/Detection3DArray on\n"
                                   "/kbrec/detections (id = anchor id, hypotheses = class distribution) and as\n"
                                   "visualization_msgs/MarkerArray on /kbrec/markers (boxes and labels for RViz), at the\n"
                                   "frame's bag time; at the end into the store. The input bag is only read; OUT_BAG\n"
                                   "appears only once complete, and is never overwritten.",
                       epilog="exit status: 0 replayed, 2 bad input (not a bag, a missing topic, a malformed message)\n\n"
                              "examples:\n"
                              "  kbrec replay robot.bag tabletop.npz --local points.npz --tf -o recognised.bag\n"
                              "  kbrec replay frames.mcap points.npz --cloud-topic /camera/depth/points --up 0 -1 0 \\\n"
                              "      -o out.bag --storage mcap\n"
                              "  kbrec replay detector.bag tabletop.npz --detections-topic /detections --store world/\n"
                              "  ros2 bag play recognised.bag   (RViz: fixed frame map, MarkerArray on /kbrec/markers)")
    p.add_argument("bag", metavar="BAG", help="the input bag: its folder (with metadata.yaml) or a .db3 or .mcap file")
    p.add_argument("model", metavar="MODEL", help="CRF or local model (kbrec train), or a point recogniser "
                                                  "(kbrec train --recognizer points) for its confidences alone")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--cloud-topic", metavar="T", help="sensor_msgs/PointCloud2 topic (default: the bag's only one)")
    src.add_argument("--detections-topic", metavar="T",
                     help="vision_msgs/Detection3DArray topic of a detector (default, when the bag has no clouds: its "
                          "only one)")
    p.add_argument("--local", metavar="POINTS", help="point recogniser whose confidences the CRF uses (clouds)")
    p.add_argument("--ontology", metavar="ONTOLOGY", help="ontology, when the model's is not a shipped domain")
    pose = p.add_mutually_exclusive_group()
    pose.add_argument("--tf", action="store_true", help="the sensor's pose from the bag's /tf and /tf_static")
    pose.add_argument("--up", type=float, nargs=3, metavar=("X", "Y", "Z"),
                      help="no tf: the sensor's rough up direction, to level each cloud (0 -1 0 for an optical frame)")
    p.add_argument("--world-frame", metavar="F",
                   help="with --tf the world frame (default map, else odom); without, the frame name the anchors are "
                        "written in (default kbrec_level for clouds, the detections' frame for detections)")
    p.add_argument("-o", "--output", metavar="OUT_BAG", help="the output bag to write (a new folder)")
    p.add_argument("--storage", choices=["sqlite3", "mcap"], default="sqlite3",
                   help="the output bag's storage format (default: sqlite3)")
    add_store_options(p, verify=True, help="also write the final anchors into this store (a directory, or a SPARQL "
                      "1.1 server's URL)")
    p.add_argument("--robot", default="robot", help="the robot's name: its named graph in the store (default: robot)")
    p.add_argument("--workers", type=_workers, metavar="N", default=-1,
                   help="processes that read and segment the clouds side by side, each every N-th frame, while this "
                        "one anchors and recognises (default: one per core; 0: all in this process)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_replay)


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"not a number of processes (0 or more): {text!r}")
    return value
