"""Helpers shared by subcommands: JSON output and progress bars on stderr."""
from __future__ import annotations

import json
import sys
import time
from typing import Iterable, Iterator, TypeVar

T = TypeVar("T")


def print_json(obj) -> None:
    print(json.dumps(obj, indent=2, allow_nan=False))


def progress(items: Iterable[T], total: int | None = None, desc: str = "", quiet: bool = False
             ) -> Iterator[T]:
    """Yield ``items`` while drawing a one-line progress bar with ETA on stderr."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    if quiet:
        yield from items
        return
    t0 = time.monotonic()
    done = 0
    last = 0.0

    def draw(final=False):
        el = time.monotonic() - t0
        if total:
            frac = done / total
            eta = el / done * (total - done) if done else float("nan")
            bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
            msg = f"\r{desc} [{bar}] {done}/{total} {el:5.1f}s ETA {eta:5.1f}s"
        else:
            msg = f"\r{desc} {done} {el:5.1f}s"
        sys.stderr.write(msg + ("\n" if final else ""))
        sys.stderr.flush()

    for item in items:
        yield item
        done += 1
        now = time.monotonic()
        if now - last > 0.2:
            draw()
            last = now
    draw(final=True)
