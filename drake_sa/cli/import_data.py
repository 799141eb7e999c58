"""``drake-sa import``: convert a recorded dataset to gaze episodes (numpy only, no Drake).

``drake-sa import gaipat SRC --out DIR [--participants ID,...] [--setup S] [--strict]`` writes
one episode folder per GAIPAT table recording (:mod:`drake_sa.trackers.gaipat`) as
``DIR/ID_FIGURE``, ready for ``drake-sa replay DIR/*``. ``--out`` is checked before any
recording is read (a file there is an error), and a failed write names the folder. A recording
the reader refuses is skipped, not the import: one line names its file, line and column and the
reason, the summary counts the skipped ones, and the import fails only when nothing was
imported; ``--strict`` stops at the first refusal instead.
"""

from __future__ import annotations

import argparse
import logging
import sys

from drake_sa.cli.outputs import nonempty_path
from drake_sa.errors import DataFileError, DrakeSaError

_log = logging.getLogger(__name__)

FORMATS = ("gaipat",)


def _ids(text: str) -> list[str]:
    ids = [v.strip() for v in text.split(",") if v.strip()]
    if not ids:
        raise argparse.ArgumentTypeError(f"expected comma-separated participant ids, got {text!r}")
    return ids


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Registers ``drake-sa import``."""
    p = subparsers.add_parser(
        "import", help="convert a recorded gaze dataset to episode folders",
        description="Convert a recorded dataset to episode folders (gaze.csv, objects.csv, "
        "events.csv, episode.json) that drake-sa replay scores. gaipat: every "
        "participants/ID/FIGURE/table recording of a GAIPAT folder, in cm on the table plane, one "
        "event per grasp of a block from the stock.")
    p.add_argument("format", choices=FORMATS, help="the dataset's format")
    p.add_argument("source", type=nonempty_path, metavar="SRC", help="the dataset folder")
    p.add_argument("--out", type=nonempty_path, required=True, metavar="DIR",
                   help="where to write the episode folders (created)")
    p.add_argument("--participants", type=_ids, default=None, metavar="ID,...",
                   help="only these participants (default: all)")
    p.add_argument("--setup", choices=("all", "head_mounted", "remote"), default="all",
                   help="only the participants of this eye-tracker configuration, from "
                   "SRC/setup/participants.csv (default: all)")
    p.add_argument("--strict", action="store_true",
                   help="stop at the first recording the reader refuses (default: skip it, "
                   "say why, and go on)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Reads every recording, writes its episode folder, prints one summary line."""
    from drake_sa.trackers.episodes import write_episode
    from drake_sa.trackers.gaipat import (
        block_names,
        load_recording,
        participant_setups,
        recording_folders,
    )

    taken = next((p for p in [args.out, *args.out.parents] if p.exists()), None)
    if taken is not None and not taken.is_dir():
        raise DrakeSaError(f"--out {args.out}: {taken} is a file, not a folder")
    folders = recording_folders(args.source, args.participants)
    names = block_names(args.source / "setup" / "blocks.csv")
    if args.setup != "all":
        setups = participant_setups(args.source)
        folders = [f for f in folders if setups.get(f.parent.parent.name) == args.setup]
        if not folders:
            raise DrakeSaError(f"{args.source}: no recordings of {args.setup} participants")
    events, written, skipped = 0, [], []
    for folder in folders:
        try:
            episode = load_recording(folder, names)
        except DataFileError as e:
            if args.strict:
                raise
            print(f"skipped {folder}: {e}", file=sys.stderr)
            skipped.append(folder)
            continue
        try:
            write_episode(episode, args.out / episode.name)
        except OSError as e:
            raise DrakeSaError(f"--out {args.out / episode.name}: cannot write "
                               f"({e.strerror or e})") from None
        events += episode.num_events
        written.append(folder)
    participants = {f.parent.parent.name for f in written}
    print(f"{len(written)} episodes of {len(participants)} participants, {events} events "
          f"-> {args.out}" + (f"; {len(skipped)} recordings skipped (above)" if skipped else ""))
    if not written:
        raise DrakeSaError(f"{args.source}: none of its {len(folders)} recordings could be read")
    return 0
