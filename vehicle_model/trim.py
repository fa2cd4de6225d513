"""Trim: the actuator settings that hold the vehicle on a straight course at a given speed.

Facts of the vehicle, not of any controller: the table build, the
controllers, the baselines and the benchmarks all price thrust against the
trim thrust and start the propeller at the straight-run rate.

On a straight run in still water u_dot = 0 and v = r = 0, so the surge
equation (Prestero 2001, eq. 4.x) reduces to T(n) = -X_u|u| u|u|.
"""

from __future__ import annotations

import math

from vehicle_model.params import ModelCoefficients

__all__ = ["straight_run_rpm", "trim_thrust_n"]


def trim_thrust_n(speed_mps: float, k: ModelCoefficients) -> float:
    """Thrust (N) that balances drag on a straight run at ``speed_mps``: -X_u|u| u|u|."""
    return -k.X_uu * speed_mps * abs(speed_mps)


def straight_run_rpm(speed_mps: float, k: ModelCoefficients) -> float:
    """Propeller rate (rpm) whose thrust holds ``speed_mps`` on a straight course, clipped to the limits."""
    thrust = max(trim_thrust_n(speed_mps, k), 0.0)
    rpm = k.rpm_ref * math.sqrt(thrust / k.thrust_ref_n)
    return min(max(rpm, k.rpm_min), k.rpm_max)
