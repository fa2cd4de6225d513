"""The rudder while the propeller is stopped: hold a heading instead of leaving the fins neutral.

A REMUS 100 hull is directionally unstable (the Munk moment): coasting with
the rudder neutral, the emulated vehicle's yaw rate grows from its last
manoeuvre to 5 deg/s and it turns through 60 degrees while it slows and
surfaces.  At the end of paper-fig6's and the survey line's paths two wings
12 m apart turned into each other that way.  While it still has way on, the
rudder has authority, so the vehicle holds a heading, a PD law on the
estimate:

    delta = sat(k_psi wrap(psi_hold - psi) - k_r r,  +-delta_max)

Which heading.  Flying the path, the path's: the fleet shares it, and
coasts on it side by side (one that held its own heading, caught
mid-correction, crossed into its wing at the end of gen-legs-46-short).
Circling its own slot when the propeller stopped (a hold, or a RECOVERY
entered there), the one it had: the loiter circles of two slots 12 m apart
overlap, and in acoustic-silence-long two vehicles that stopped on theirs
5 s apart, both heading north-west, both turned east to the path's heading
and came up 0.8 m apart; straight on is also what a neighbour tracking the
hull predicts (autonomy/formation/contacts.py).  Either is left only when
its coast would carry the vehicle within the hard separation of a hull it
sees or the floor of a mapped rock (``separation_min_m``,
``safety_floor_m``): then, within 90 deg of it, the heading whose coast
keeps the largest margin, the nearest of those as good
(:func:`clear_coast_heading_rad`).  Only what the vehicle sees is kept
clear of (its contacts, the map): a neighbour's NAV, seconds old and
dead-reckoned at the speed it flew before it too stopped, would turn every
vehicle at the end of the path away from the ones behind it.

Signs: the rudder is starboard-positive, and a starboard rudder turns the
vehicle to starboard (positive r; vehicle_model.steady_turn: +5 deg at
1500 rpm gives +9.6 deg/s).  Gains per radian; the rudder saturates long
before they matter at low speed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from autonomy.control.cost import coast_tail_ne_m, obstacle_clearance_m
from autonomy.records import Estimate
from bridge.angles import wrap_pi

FloatArray = NDArray[np.float64]

__all__ = [
    "COAST_HEADING_OFFSETS_RAD",
    "COAST_LOOKAHEAD_S",
    "HEADING_GAIN",
    "RATE_GAIN_S",
    "clear_coast_heading_rad",
    "coast_margins_m",
    "coast_rudder_rad",
]

HEADING_GAIN = 1.0
"""k_psi: rad of rudder per rad of heading error."""
RATE_GAIN_S = 3.0
"""k_r: rad of rudder per rad/s of yaw rate (damps the turn the unstable hull starts)."""


def coast_rudder_rad(est: Estimate, hold_heading_rad: float, rudder_max_rad: float) -> float:
    """The rudder angle (rad) that holds ``hold_heading_rad`` while the propeller is stopped."""
    delta = HEADING_GAIN * float(wrap_pi(hold_heading_rad - est.psi_rad)) - RATE_GAIN_S * est.r_radps
    return max(-rudder_max_rad, min(rudder_max_rad, delta))


COAST_HEADING_OFFSETS_RAD = np.radians(np.arange(-90.0, 91.0, 15.0))
"""The headings a coast may hold, off the preferred one (rad): past 90 deg the rudder has no way on to get there."""
COAST_LOOKAHEAD_S = 15.0
"""How far ahead a coast is priced (s): a REMUS 100 from 1.5 m/s is down to 0.6 m/s by then."""


def coast_margins_m(
    start_ne_m: tuple[float, float],
    speed_mps: float,
    headings_rad: FloatArray,
    current_ne_mps: tuple[float, float],
    times_s: FloatArray,
    drag_per_m: float,
    hulls_ne_m: FloatArray,
    separation_min_m: float,
    centers_ne_m: FloatArray,
    radii_m: FloatArray,
    floor_m: float,
) -> FloatArray:
    """(K,) the least margin (m) of a coast on each heading: beyond separation_min_m of a hull, the floor of a rock.

    headings_rad: (K,); times_s: (T,) after now; hulls_ne_m: (N, T, 2) each
    hull's predicted position at those times; centers_ne_m (M, 2), radii_m
    (M,).  The coast is taken straight along the heading from now (the
    turn to it is not modelled: at coasting speed it takes a few metres).
    inf with nothing to keep from.
    """
    k = headings_rad.shape[0]
    start = np.repeat(np.asarray(start_ne_m, dtype=np.float64)[:, None], k, axis=1)  # (2, K)
    tail = coast_tail_ne_m(start, headings_rad, np.full(k, speed_mps), current_ne_mps, times_s, drag_per_m)
    margin = np.full(k, np.inf)
    if hulls_ne_m.shape[0]:
        gap = tail[None] - hulls_ne_m[:, :, :, None]  # (N, T, 2, K)
        margin = np.minimum(margin, np.hypot(gap[:, :, 0], gap[:, :, 1]).min(axis=(0, 1)) - separation_min_m)
    if radii_m.shape[0]:
        path = np.concatenate([start[None], tail])  # from now: a rock between now and the first sample counts
        margin = np.minimum(margin, (obstacle_clearance_m(path, centers_ne_m, radii_m) - floor_m).min(axis=0))
    return margin


def clear_coast_heading_rad(
    preferred_rad: float, held_rad: float | None, margin_of: Callable[[FloatArray], FloatArray], tolerance_m: float
) -> float:
    """The heading to coast on: ``held_rad`` (turned to before) while it keeps clear, else the preferred while it does.

    Else, of the preferred's offsets (:data:`COAST_HEADING_OFFSETS_RAD`),
    the nearest to it of those within ``tolerance_m`` of the largest margin.
    ``margin_of`` gives (K,) margins for (K,) headings (:func:`coast_margins_m`).
    """
    candidates = preferred_rad + COAST_HEADING_OFFSETS_RAD
    if held_rad is not None:
        candidates = np.concatenate([[held_rad], candidates])
    margin = margin_of(candidates)
    if held_rad is not None and margin[0] >= 0.0:
        return held_rad
    offsets = np.abs(wrap_pi(candidates - preferred_rad))
    if margin[int(np.argmin(offsets))] >= 0.0:
        return preferred_rad
    as_good = margin >= margin.max() - tolerance_m
    return float(candidates[np.flatnonzero(as_good)[np.argmin(offsets[as_good])]])
