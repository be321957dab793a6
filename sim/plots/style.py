"""The one matplotlib set-up: figures are written to files, never shown."""
from __future__ import annotations

__all__ = ["pyplot"]


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (renders to files; needs no display).

    Imported on first use, so that modules that only sometimes draw do not pay matplotlib's
    import time.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
