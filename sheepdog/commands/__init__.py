"""One module per subcommand; each defines ``register(subparsers)`` and ``run(args) -> int``."""

from __future__ import annotations

import argparse


class CommandError(Exception):
    """A bad argument or an unavailable feature: the CLI prints it and exits 2."""


def not_available(feature: str) -> CommandError:
    """Error for a subcommand whose backend is not built yet (exit code 2)."""
    return CommandError(f"'{feature}' is not available yet in this version of sheepdog")


def parse_range(text: str, name: str) -> tuple[int, int]:
    """Parse ``A:B`` into integers (A < B for seeds, A <= B for counts)."""
    try:
        a, b = (int(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} must look like A:B, got {text!r}") from None
    if a > b:
        raise argparse.ArgumentTypeError(f"{name} {text!r}: start must not exceed end")
    return a, b


def seed_range(text: str) -> tuple[int, int]:
    """``--seeds A:B``: seeds A..B-1, 0 <= A < B."""
    a, b = parse_range(text, "--seeds")
    if a < 0 or a == b:
        raise argparse.ArgumentTypeError(f"--seeds A:B needs 0 <= A < B, got {text!r}")
    return a, b


def particle_range(text: str) -> tuple[int, int]:
    """``--particles MIN:MAX`` within ``planner.workspace.PARTICLE_RANGE`` (74..1000)."""
    from planner.workspace import PARTICLE_RANGE

    lo, hi = parse_range(text, "--particles")
    a, b = PARTICLE_RANGE
    if not a <= lo <= hi <= b:
        raise argparse.ArgumentTypeError(
            f"--particles needs {a} <= MIN <= MAX <= {b}, got {text!r}"
        )
    return lo, hi


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if k < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return k
