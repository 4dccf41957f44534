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
