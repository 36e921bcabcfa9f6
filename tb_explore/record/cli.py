"""``python -m tb_explore bag recover IN.mcap [OUT.mcap]``: make a cut bag whole again.

A bag whose recording was killed has no summary or footer, and mcap's default reader (and
ros2 bag) refuse it. ``recover`` reads it from the start up to its last complete chunk and
writes those messages, with the bag's schemas, channels and metadata, into a complete bag:
``OUT.mcap``, by default ``IN.recovered.mcap`` beside it (``OUT`` may be ``IN`` itself: it is
replaced only once the new bag is written).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from tb_explore.cli import OneLineParser
from tb_explore.errors import TbExploreError

PROG = "tb-explore bag"


def build_parser() -> argparse.ArgumentParser:
    """The bag command's parser (one sub-command: recover)."""
    p = OneLineParser(prog=PROG, description="Tools for the ROS 2 bags of runs.")
    sub = p.add_subparsers(
        dest="command", required=True, metavar="recover", parser_class=OneLineParser
    )
    rec = sub.add_parser(
        "recover",
        help="rewrite a bag cut by a kill, up to its last complete chunk, as a valid bag",
        description="Rewrite a bag cut by a kill, up to its last complete chunk, as a valid bag.",
    )
    rec.add_argument("source", type=Path, metavar="IN.mcap", help="the cut bag")
    rec.add_argument(
        "out",
        type=Path,
        nargs="?",
        metavar="OUT.mcap",
        help="where to write the recovered bag (default IN.recovered.mcap)",
    )
    rec.add_argument("--quiet", action="store_true", help="no summary line")
    return p


def default_out(source: Path) -> Path:
    """``run.mcap`` -> ``run.recovered.mcap`` beside it."""
    return source.with_name(f"{source.stem}.recovered.mcap")


def recover(source: Path, out: Path | None) -> tuple[Path, int, str]:
    """Recover ``source`` into ``out`` (default ``default_out``): the path written, the
    number of messages, and how the source ended ("" when it was complete)."""
    from tb_explore.record.bag import require_record_extra
    from tb_explore.record.read import bag_file
    from tb_explore.record.recover import rewrite, salvage

    require_record_extra()
    if not source.exists():
        raise TbExploreError(f"'{source}' does not exist")
    file = bag_file(source)
    target = out if out is not None else default_out(file)
    if not target.parent.is_dir():
        raise TbExploreError(f"cannot write '{target}': no such folder")
    if target.is_dir():
        raise TbExploreError(f"'{target}' is a folder: name the recovered bag's file")
    found = salvage(file)
    n = rewrite(found, target)
    return target, n, "" if found.complete else found.describe_cut()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``tb-explore bag``; returns the exit code."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        target, n, cut = recover(args.source, args.out)
    except TbExploreError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"\n{PROG}: interrupted\n")
        return 130
    if not args.quiet:
        how = cut if cut else f"'{args.source}' was complete"
        print(f"{target}: {n} messages ({how})")
    return 0
