"""``python -m tb_explore worlds generate --kind K --count N --seed S --out DIR``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from tb_explore.cli import PROG, OneLineParser, finite_number
from tb_explore.worldgen.generate import DOOR_KINDS, KINDS, MAX_COUNT, write_worlds


def build_parser() -> argparse.ArgumentParser:
    """Parser of the ``worlds`` command."""
    p = OneLineParser(prog=f"{PROG} worlds", description="Generate or list worlds.")
    sub = p.add_subparsers(dest="action", required=True, parser_class=OneLineParser)
    gen = sub.add_parser("generate", help="write random contest-like SDF worlds")
    gen.add_argument("--kind", choices=KINDS, required=True)
    gen.add_argument("--count", type=int, default=1, help=f"worlds to write (1..{MAX_COUNT})")
    gen.add_argument("--seed", type=int, default=0, help="any integer")
    gen.add_argument(
        "--door-width",
        type=finite_number,
        default=None,
        metavar="M",
        help=f"clear width [m] of every door ({', '.join(DOOR_KINDS)} only; "
        "default: drawn from the seed)",
    )
    gen.add_argument("--out", type=Path, required=True)
    sub.add_parser("list", help="list the bundled worlds")
    return p


def main(argv: Sequence[str]) -> int:
    """Run the ``worlds`` command; returns the exit code."""
    args = build_parser().parse_args(list(argv))
    if args.action == "list":
        from tb_explore.paths import bundled_worlds

        print("\n".join(bundled_worlds()))
        return 0
    try:
        paths = write_worlds(args.kind, args.count, args.seed, args.out, args.door_width)
    except (ValueError, OSError) as exc:
        sys.stderr.write(f"{PROG} worlds: error: {exc}\n")
        return 2
    for path in paths:
        print(path)
    return 0
