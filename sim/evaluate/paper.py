"""The paper's reported accuracy (Dougherty & Lee 2016, Sec. V.B), the one home of its bounds.

In hover at about 0.76 m the worst altitude error was 1.6 cm (about 2.1 % of h) and the worst
ground-normal error 2.2 deg. The gate's defaults, the sweep's "meets the paper" column, the hover
experiment's comparison row and the demo's plot lines all read these names.
"""
from __future__ import annotations

__all__ = ["PAPER_MAX_E_H_M", "PAPER_MAX_E_H_PCT", "PAPER_MAX_E_P_DEG", "PAPER_HOVER_ALTITUDE_M"]

#: Worst altitude error, m (Sec. V.B).
PAPER_MAX_E_H_M = 0.016
#: Worst altitude error as a percentage of h, % (1.6 cm of 0.76 m).
PAPER_MAX_E_H_PCT = 2.1
#: Worst ground-normal error e_p, deg (Sec. V.B).
PAPER_MAX_E_P_DEG = 2.2
#: Hover altitude implied by the two altitude figures: h = 1.6 cm / 2.1 % = 0.76 m.
PAPER_HOVER_ALTITUDE_M = 0.76
