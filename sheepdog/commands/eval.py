"""`sheepdog eval` (see the spec)."""

from __future__ import annotations

import argparse

from sheepdog.commands import not_available


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="eval (not available yet)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise not_available("sheepdog eval")
