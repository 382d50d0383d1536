"""Command-line argument types and output-path checks shared by every ``morpho`` command.

argparse's ``type=int`` takes ``-1`` and ``10**400``, ``type=float`` takes ``nan`` and
``inf``; an output path is only found wrong when the write fails, after the work (a
traceback and a half-made result). These types and checks say it first, in one line, the way
argparse reports a bad choice (exit 2). Pure Python: nothing here imports rclpy.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Callable

from .config import ConfigError


def int_in(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: a decimal integer in [lo, hi] (ASCII digits only)."""
    def parse(text: str) -> int:
        t = text.strip()
        # int() also takes '1_0' and full-width digits; a seed or a count is plain ASCII
        body = t[1:] if t[:1] in "+-" else t
        if not body.isascii() or not body.isdigit() or len(body) > 19:
            raise argparse.ArgumentTypeError(f"invalid integer: {text[:40]!r}")
        v = int(t)
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(
                f"must be in [{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}], got {v}")
        return v
    parse.__name__ = "integer"           # argparse names the type in its message
    return parse


def float_in(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
             unit: str = "") -> Callable[[str], float]:
    """An argparse ``type``: a finite float in [lo, hi] (``(lo, hi]`` with ``lo_open``)."""
    def parse(text: str) -> float:
        t = text.strip()
        if not t.isascii() or "_" in t:
            raise argparse.ArgumentTypeError(f"invalid number: {text[:40]!r}")
        try:
            v = float(t)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid number: {text[:40]!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be finite, got {v}")
        if (lo is not None and (v < lo or (lo_open and v == lo))) or (hi is not None and v > hi):
            left = "(" if lo_open else "["
            raise argparse.ArgumentTypeError(
                f"must be in {left}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
                f"{' ' + unit if unit else ''}, got {v:g}")
        return v
    parse.__name__ = "number"
    return parse


def _first_file_ancestor(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path`` if it is not a directory (mkdir would fail)."""
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def check_output_file(path: str | Path, flag: str) -> Path:
    """``path`` can be written as a file: not a directory, no parent that is a file."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError("<command line>", flag, str(p), "is a directory; give a file name")
    bad = _first_file_ancestor(p)
    if bad is not None:
        raise ConfigError("<command line>", flag, str(p), f"{bad} is a file, not a directory")
    if p.exists() and not os.access(p, os.W_OK):
        raise ConfigError("<command line>", flag, str(p), "is not writable")
    return p


def check_output_dir(path: str | Path, flag: str) -> Path:
    """``path`` can be (made and) written as a directory: not a file, no parent that is a file."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError("<command line>", flag, str(p), "is a file; give a directory")
    bad = _first_file_ancestor(p)
    if bad is not None:
        raise ConfigError("<command line>", flag, str(p), f"{bad} is a file, not a directory")
    if p.is_dir() and not os.access(p, os.W_OK | os.X_OK):
        raise ConfigError("<command line>", flag, str(p), "is not writable")
    return p


__all__ = ["int_in", "float_in", "check_output_file", "check_output_dir"]
