"""Progress reporting on stderr for long library work (renders, datasets, sweeps), built on tqdm.

On a terminal it is tqdm's one-line bar with rate and ETA, redrawn in place. When stderr is not a
terminal (a CI log, a file) every update is a line of its own, so that a log shows how far the
job got. ``quiet`` prints nothing. Only stderr is written: stdout stays for results (tables, JSON).
"""
from __future__ import annotations

import sys
from typing import Iterable, Iterator, TextIO, TypeVar

__all__ = ["T", "progress"]

T = TypeVar("T")


class _LogLines:
    """A text stream for tqdm that turns its in-place redraws into one line per update."""

    def __init__(self, stream: TextIO):
        self._stream = stream
        self._last = ""

    def write(self, text: str) -> None:
        for part in text.replace("\r", "\n").split("\n"):
            part = part.rstrip()
            # tqdm redraws the final count on close, with a bar whose width follows the rate's
            # text: the count alone ("5/5", or "sweep: 3" unsized) says whether it is new.
            count = part.split("|")[-1].split(" [")[0].strip()
            if part and count != self._last:
                self._stream.write(part + "\n")
                self._last = count

    def flush(self) -> None:
        self._stream.flush()


def progress(items: Iterable[T], total: int | None = None, desc: str = "", quiet: bool = False,
             stream: TextIO | None = None) -> Iterator[T]:
    """Yield ``items`` while reporting progress on ``stream`` (default: stderr).

    Parameters
    ----------
    items : the work; its ``len`` is the total unless ``total`` is given.
    total : number of items (None with an unsized iterable: a count without ETA).
    desc : what is being done, the line's prefix.
    quiet : report nothing.
    stream : where to report (a terminal: a bar redrawn in place; anything else: lines).
    """
    if quiet:
        yield from items
        return
    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    tty = bool(getattr(stream, "isatty", lambda: False)())
    out = stream if tty else _LogLines(stream)
    with tqdm(items, total=total, desc=desc, file=out, ascii=not tty, dynamic_ncols=tty,
              mininterval=0.2 if tty else 0.0, miniters=None if tty else 1,
              ncols=None if tty else 80) as bar:
        yield from bar
