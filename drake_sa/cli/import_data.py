"""``drake-sa import``: convert a recorded dataset to gaze episodes (numpy only, no Drake).

``drake-sa import gaipat SRC --out DIR [--participants ID,...] [--setup S] [--strict]`` writes
one episode folder per GAIPAT table recording (:mod:`drake_sa.trackers.gaipat`) as
``DIR/ID_FIGURE``, ready for ``drake-sa replay DIR/*``. ``--out`` is checked before any
recording is read (a file there is an error), and a failed write names the folder. Each
recording is read with its configuration's conventions (SRC/setup/participants.csv: head-mounted
or remote), and defects whose intent is clear are repaired (sorted, exact copies dropped, a
known scale rescaled: :data:`drake_sa.trackers.gaipat.REPAIR_KINDS`), each recorded in the
episode's episode.json. A recording the reader cannot repair is skipped, not the import: one
line names its file, line and column and the reason. The summary counts the episodes per
configuration, the repairs by kind and the skipped recordings; the import fails only when
nothing was imported, or on data that breaks the dataset's conventions
(:class:`drake_sa.errors.DatasetError`: no setup/, an unknown participant, timestamps in
seconds). ``--strict`` stops at the first defect instead, repairable or not.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from drake_sa.cli.outputs import nonempty_path
from drake_sa.errors import DataFileError, DatasetError, DrakeSaError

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
                   help="stop at the first defect of a recording, even one the reader could "
                   "repair (default: repair what is clear, skip a recording that is not, say "
                   "why, and go on)")
    p.set_defaults(run=run)
    return p


def _repair_summary(repairs: list[tuple[Path, dict]]) -> list[str]:
    """One line per kind of repair: rows and recordings, most recordings first."""
    kinds: dict[str, tuple[int, set]] = {}
    for folder, r in repairs:
        rows, folders = kinds.get(r["kind"], (0, set()))
        kinds[r["kind"]] = (rows + r["rows"], folders | {folder})
    return [f"  {kind}: {rows} rows in {len(folders)} recordings"
            for kind, (rows, folders) in sorted(kinds.items(), key=lambda kv: -len(kv[1][1]))]


def run(args: argparse.Namespace) -> int:
    """Reads every recording, writes its episode folder, prints the summary."""
    from drake_sa.trackers.episodes import write_episode
    from drake_sa.trackers.gaipat import (
        block_names,
        load_recording,
        recording_folders,
        recording_setups,
    )

    taken = next((p for p in [args.out, *args.out.parents] if p.exists()), None)
    if taken is not None and not taken.is_dir():
        raise DrakeSaError(f"--out {args.out}: {taken} is a file, not a folder")
    folders = recording_folders(args.source, args.participants)
    setups = recording_setups(args.source, folders)
    names = block_names(args.source / "setup" / "blocks.csv")
    if args.setup != "all":
        folders, setups = ([f for f, s in zip(folders, setups) if s == args.setup],
                           [args.setup] * sum(s == args.setup for s in setups))
        if not folders:
            raise DrakeSaError(f"{args.source}: no recordings of {args.setup} participants")
    events, written, skipped, repairs = 0, {}, [], []
    for folder, setup in zip(folders, setups):
        try:
            episode = load_recording(folder, names, setup=setup, strict=args.strict)
        except DatasetError:
            raise                                  # the dataset's conventions: no recording is
        except DataFileError as e:                 # read right, so the import stops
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
        written[folder] = setup
        repairs += [(folder, r) for r in episode.repairs]
    participants = {f.parent.parent.name for f in written}
    per_setup = ", ".join(
        f"{s} {sum(v == s for v in written.values())} of "
        f"{len({f.parent.parent.name for f, v in written.items() if v == s})}"
        for s in dict.fromkeys(sorted(written.values())))
    print(f"{len(written)} episodes of {len(participants)} participants, {events} events "
          f"-> {args.out}" + (f" ({per_setup})" if written else ""))
    if repairs:
        print(f"repaired {len({f for f, _ in repairs})} recordings, by kind:")
        print("\n".join(_repair_summary(repairs)))
    print(f"skipped {len(skipped)} recordings" + (" (the reason of each above):" if skipped
                                                   else ""))
    for folder in skipped:
        print(f"  {folder}")
    if not written:
        raise DrakeSaError(f"{args.source}: none of its {len(folders)} recordings could be read")
    return 0
