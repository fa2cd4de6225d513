"""The rudder while the propeller is stopped: hold a heading instead of leaving the fins neutral.

A REMUS 100 hull is directionally unstable (the Munk moment): coasting with
the rudder neutral, the emulated vehicle's yaw rate grows from its last
manoeuvre to 5 deg/s and it turns through 60 degrees while it slows and
surfaces.  At the end of paper-fig6's and the survey line's paths two wings
12 m apart turned into each other that way.  While it still has way on, the
rudder has authority, so the vehicle holds the path's heading, a PD law on
the estimate:

    delta = sat(k_psi wrap(psi_hold - psi) - k_r r,  +-delta_max)

Signs: the rudder is starboard-positive, and a starboard rudder turns the
vehicle to starboard (positive r; vehicle_model.steady_turn: +5 deg at
1500 rpm gives +9.6 deg/s).  Gains per radian; the rudder saturates long
before they matter at low speed.
"""

from __future__ import annotations

from autonomy.records import Estimate
from bridge.angles import wrap_pi

__all__ = ["HEADING_GAIN", "RATE_GAIN_S", "coast_rudder_rad"]

HEADING_GAIN = 1.0
"""k_psi: rad of rudder per rad of heading error."""
RATE_GAIN_S = 3.0
"""k_r: rad of rudder per rad/s of yaw rate (damps the turn the unstable hull starts)."""


def coast_rudder_rad(est: Estimate, hold_heading_rad: float, rudder_max_rad: float) -> float:
    """The rudder angle (rad) that holds ``hold_heading_rad`` while the propeller is stopped."""
    delta = HEADING_GAIN * float(wrap_pi(hold_heading_rad - est.psi_rad)) - RATE_GAIN_S * est.r_radps
    return max(-rudder_max_rad, min(rudder_max_rad, delta))
