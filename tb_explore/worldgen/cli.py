"""``python -m tb_explore worlds generate --kind K --count N --seed S --out DIR``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from tb_explore.cli import PROG, _OneLineParser
from tb_explore.worldgen.generate import KINDS, write_worlds


def build_parser() -> argparse.ArgumentParser:
    """Parser of the ``worlds`` command."""
    p = _OneLineParser(prog=f"{PROG} worlds", description="Generate or list worlds.")
    sub = p.add_subparsers(dest="action", required=True, parser_class=_OneLineParser)
    gen = sub.add_parser("generate", help="write random contest-like SDF worlds")
    gen.add_argument("--kind", choices=KINDS, required=True)
    gen.add_argument("--count", type=int, default=1)
    gen.add_argument("--seed", type=int, default=0)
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
    if args.count < 1:
        sys.stderr.write(f"{PROG} worlds: error: --count must be at least 1\n")
        return 2
    for path in write_worlds(args.kind, args.count, args.seed, args.out):
        print(path)
    return 0
