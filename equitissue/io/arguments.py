"""Argument types of the command line and of the studies' options (``argparse`` ``type=``).

Each parses one option's text and raises :class:`argparse.ArgumentTypeError`
(or ``ValueError`` for text that is no number) naming what is wrong, so that
the parser stops with a usage error that names the option before any work
is done.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["non_negative", "non_negative_int", "positive_finite", "positive_int"]


def positive_int(text: str) -> int:
    """An integer > 0 (sizes, seeds per group, repeats)."""
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a seed, a number of hops, 0 meaning off)."""
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text}")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0 (stiffnesses, loads, spreads)."""
    value = float(text)
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def positive_finite(text: str) -> float:
    """A finite number > 0 (tolerances, times, budgets)."""
    value = float(text)
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value
