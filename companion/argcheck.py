"""Argument checks shared by every ``orbit`` subcommand: argparse ``type=`` converters that refuse
non-finite and out-of-range numbers (argparse turns them into the one-line, exit-2 error), and the
output-folder check. No heavy imports: ``orbit --help`` loads this.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from .law.params import ConfigError


def real(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False,
         example: str = ""):
    """A finite float in ``[lo, hi]`` (``(lo`` / ``hi)`` when open); None bounds are unbounded."""
    lo_s = "" if lo is None else ("(" if lo_open else "[") + f"{lo:g}"
    hi_s = "" if hi is None else f"{hi:g}" + (")" if hi_open else "]")
    if lo is not None and hi is not None:
        want = f"a number in {lo_s}, {hi_s}"
    elif lo is not None:
        want = f"a number {'>' if lo_open else '>='} {lo:g}"
    elif hi is not None:
        want = f"a number {'<' if hi_open else '<='} {hi:g}"
    else:
        want = "a finite number"
    fix = f" (fix: e.g. {example})" if example else ""

    def convert(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}{fix}") from None
        bad = (not math.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo))
               or (hi is not None and (v >= hi if hi_open else v > hi)))
        if bad:
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}{fix}")
        return v

    convert.__name__ = "number"
    return convert


def integer(lo: int | None = None, hi: int | None = None, *, example: str = ""):
    """An integer in ``[lo, hi]``."""
    want = ("an integer" + (f" >= {lo}" if lo is not None and hi is None else "")
            + (f" in {lo}..{hi}" if lo is not None and hi is not None else ""))
    fix = f" (fix: e.g. {example})" if example else ""

    def convert(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}{fix}") from None
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}{fix}")
        return v

    convert.__name__ = "integer"
    return convert


def out_dir(path: str | os.PathLike, flag: str) -> Path:
    """Create (if needed) and return a writable output folder, or raise :class:`ConfigError` naming
    ``flag``: a path that is a file, lies under a file, or can't be written."""
    p = Path(path)
    fix = "give a folder you can write, e.g. a new path under your home"
    for parent in [p, *p.parents]:
        if parent.exists() and not parent.is_dir():
            what = "is a file" if parent == p else f"is under the file {parent}"
            raise ConfigError(flag, f"{str(path)!r} {what}", fix)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(flag, f"cannot create {str(path)!r}: {exc.strerror or exc}", fix) from None
    probe = p / f".orbit-write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(flag, f"cannot write in {str(path)!r}: {exc.strerror or exc}", fix) from None
    return p
