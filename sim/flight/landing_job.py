"""One landing as a job: choose the design, fly it, and write what ``laserbench land`` writes.

The command line (sim/cli/land.py) checks its flags and prints; this module does the work:
:func:`write_table` (the landing table as CSV or JSON), :func:`fly_landing` (the paper's design,
a given switching offset, a table lookup or the resting design of sim/flight/resting.py, flown on
the contact model of sim/flight/contact.py), :func:`landing_record` (landing.json's content) and
:func:`write_landing` (trajectory.csv, the two pictures and landing.json).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from laserbench.algorithms.errors import NoAnswer
from laserbench.algorithms.io import atomic_write_text, write_json
from laserbench.algorithms.landing import (TABLE_COLUMNS, DesignParams, LandingDesign, LandingTable,
                                          design)

__all__ = ["Landing", "write_table", "fly_landing", "landing_record", "write_landing"]


def write_table(table: LandingTable, out: str | Path) -> None:
    """The landing table to ``out``: CSV (:data:`TABLE_COLUMNS`, 9 significant digits) when its
    suffix is ``.csv``, else JSON (``LandingTable.to_dict``); written atomically."""
    out = Path(out)
    if out.suffix.lower() == ".csv":
        lines = [",".join(TABLE_COLUMNS)] + [",".join(f"{v:.9g}" for v in r) for r in table.rows]
        atomic_write_text(out, "\n".join(lines) + "\n")
    else:
        write_json(out, table.to_dict())


@dataclass(frozen=True, eq=False)
class Landing:
    """A flown landing: the design, its flight and how the design was chosen.

    chosen : ``"paper"``, ``"given offset"``, ``"table"`` or ``"resting"``.
    switch_offset_m : the switching point's shift along the slope, m (negative: downhill).
    rest_tries : the resting search's designs, ``{"switch_offset_m", "impulse_ratio"}`` each.
    """

    design: LandingDesign
    flight: Any
    vehicle: Any
    chosen: str
    switch_offset_m: float
    rest_tries: list


def fly_landing(p3, x_H, x_L, vehicle, mu: float, params: DesignParams, b1_fallback, *,
                fixed: bool, table: LandingTable | None = None,
                rest_margin: float | None = None) -> Landing:
    """Choose the design and fly it to touchdown on the plane (x_L, p3) with friction ``mu``.

    ``table``: its lookup (flown with the vehicle the table was made for); else ``fixed``: the
    design of ``params`` (the paper's when its switch offset is 0); else the resting design
    (sim/flight/resting.py) with ``rest_margin``. NoAnswer when the gear never reaches the plane.
    """
    from laserbench.sim.flight.contact import Plane
    from laserbench.sim.flight.simulation import fly

    offset, tries = params.switch_offset, []
    if table is not None:
        vehicle = table.vehicle
        d = table.lookup(p3, x_H, x_L, b1_fallback)
        flight = fly(d, vehicle, Plane(x_L, p3), mu)
        chosen = "table"
    elif fixed:
        d = design(p3, x_H, x_L, vehicle, params=params, b1_fallback=b1_fallback)
        flight = fly(d, vehicle, Plane(x_L, p3), mu)
        chosen = "paper" if offset == 0.0 else "given offset"
    else:
        from laserbench.sim.flight.resting import REST_MARGIN, resting_design

        rest = resting_design(p3, x_H, x_L, vehicle, mu, params=params, b1_fallback=b1_fallback,
                              margin=REST_MARGIN if rest_margin is None else rest_margin)
        d, flight, offset, chosen = rest.design, rest.flight, rest.switch_offset_m, "resting"
        tries = [{"switch_offset_m": o, "impulse_ratio": r} for o, r in rest.tries]
    if flight.touchdown is None:
        raise NoAnswer("the gear never reached the plane")
    return Landing(d, flight, vehicle, chosen, offset, tries)


def landing_record(landing: Landing, inclination_deg: float, azimuth_deg: float, mu: float
                   ) -> dict:
    """landing.json's content (without its manifest): the design and the touchdown."""
    d = landing.design
    return {
        "frame": "world e3 down: the paper's x_H = [0, 0, 0.7] is [0, 0, -0.7] here",
        "inclination_deg": inclination_deg, "azimuth_deg": azimuth_deg, "mu": mu,
        "design": {"x_S": d.x_S.tolist(), "v_S": d.v_S.tolist(), "f": d.f, "t_S": d.t_S,
                   "t_L": d.t_L, "psi_tL": d.psi_tL, "residual_m": d.residual_m,
                   "x_H": d.x_H.tolist(), "x_L": d.x_L.tolist(), "x_T": d.x_T.tolist(),
                   "b1c": d.b1c.tolist(), "from_table": landing.chosen == "table",
                   "chosen": landing.chosen, "switch_offset_m": landing.switch_offset_m,
                   "rest_search": landing.rest_tries},
        "touchdown": landing.flight.touchdown.summary(),
    }


def write_landing(out: str | Path, landing: Landing, record: dict, command_args: dict,
                  vehicle_file: str | None, dt_s: float) -> None:
    """trajectory.csv, landing_snapshots.png, landing_timeseries.png and landing.json (``record``
    and its manifest: the command's arguments, versions, the vehicle, its file and the
    controller period dt_s) into the folder ``out``."""
    import platform

    from laserbench.sim.flight.simulation import trajectory_csv
    from laserbench.sim.plots.landing import snapshots_png, timeseries_png

    out = Path(out)
    flight, d, vehicle = landing.flight, landing.design, landing.vehicle
    td = flight.touchdown
    atomic_write_text(out / "trajectory.csv", trajectory_csv(flight.log))
    tag = f"theta = {record['inclination_deg']:g} deg, mu = {record['mu']:g}: " \
          f"{'SLID' if td.slid else 'rest'}"
    snapshots_png(out / "landing_snapshots.png", [(flight.log, d, tag)], vehicle.d,
                  vehicle.gear_depth, vehicle.gear_half_width)
    timeseries_png(out / "landing_timeseries.png", flight.log, d, tag)
    record["manifest"] = {"command": "laserbench land", "args": command_args,
                          "numpy": np.__version__, "python": platform.python_version(),
                          "vehicle": asdict(vehicle), "vehicle_file": vehicle_file, "dt_s": dt_s}
    write_json(out / "landing.json", record)
