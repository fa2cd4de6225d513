"""Line-of-sight guidance with a PID heading autopilot and a PI speed loop.

Guidance (Fossen 2011, sec. 10.3.2, lookahead-based LOS): with cross-track
error e (positive to starboard of the leg) and lookahead distance Delta_L,

    psi_d = psi_leg + atan2(-e, Delta_L).

Heading autopilot: rudder = Kp wrap(psi_d - psi) - Kd r + Ki int wrap(psi_d - psi) dt,
saturated, with the integrator frozen while the rudder is saturated (anti-windup).
Speed: u_d = u_ref - k_s s (the along-track error against the moving
reference, so it keeps its slot like the MPCs), rpm = feedforward(u_d) +
Kp_u (u_d - u) + Ki_u int (u_d - u) dt.  Like the autopilots it stands for,
it has no obstacle avoidance and no current compensation beyond what the
integrators give.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import ClassVar

from autonomy.control.config import DEFAULT_SETTINGS, LosPidConfig
from autonomy.control.types import (
    NO_CONTEXT,
    ContextSource,
    ControlDecision,
    ControllerName,
    ControlStatus,
    DecisionReason,
    LegReference,
    Reference,
)
from autonomy.lookup.frames import leg_frame
from autonomy.records import Estimate
from bridge.angles import wrap_pi
from vehicle_model import ModelCoefficients, straight_run_rpm

__all__ = ["LosPid", "LosPidConfig"]


class LosPid:
    name: ClassVar[ControllerName] = ControllerName.LOS_PID

    def __init__(
        self, k: ModelCoefficients, config: LosPidConfig | None = None, timer: Callable[[], float] = time.perf_counter
    ) -> None:
        self.k = k
        self.config = config if config is not None else DEFAULT_SETTINGS.los_pid
        self.timer = timer
        self._t: float | None = None
        self._i_heading = 0.0
        self._i_speed = 0.0
        self._last = (0.0, 0.0)

    def reset(self) -> None:
        self._t, self._i_heading, self._i_speed = None, 0.0, 0.0

    def _guidance(self, est: Estimate, reference: Reference) -> tuple[float, float]:
        """(desired heading rad, along-track error m)."""
        c = self.config
        if isinstance(reference, LegReference):
            e, s, _ = leg_frame(
                est.x_m,
                est.y_m,
                est.psi_rad,
                reference.start_ne_m,
                reference.heading_rad,
                reference.along_at(est.t_s),
            )[0]
            return reference.heading_rad + math.atan2(-e, c.lookahead_m), s
        dx, dy = est.x_m - reference.center_ne_m[0], est.y_m - reference.center_ne_m[1]
        theta = math.atan2(dy, dx)
        e = math.hypot(dx, dy) - c.loiter_radius_m  # outside the circle is "starboard" of a clockwise loop
        return theta + math.pi / 2 + math.atan2(-e, c.lookahead_m), 0.0

    def step(self, est: Estimate, reference: Reference, context: ContextSource = NO_CONTEXT) -> ControlDecision:
        t0 = self.timer()
        if not est.is_finite():
            return ControlDecision(est.t_s, *self._last, ControlStatus.BAD_INPUT, False, DecisionReason.HELD)
        c, k = self.config, self.k
        dt = 0.0 if self._t is None else max(est.t_s - self._t, 0.0)
        self._t = est.t_s
        psi_d, s = self._guidance(est, reference)
        err = float(wrap_pi(psi_d - est.psi_rad))
        raw = c.heading_kp * err - c.heading_kd * est.r_radps + c.heading_ki * self._i_heading
        rudder = min(max(raw, -k.rudder_max_rad), k.rudder_max_rad)
        if rudder == raw:  # anti-windup: integrate only while unsaturated
            self._i_heading += err * dt
        speed = reference.speed_mps if isinstance(reference, LegReference) else c.loiter_speed_mps
        u_d = min(max(speed - c.along_gain_per_s * s, c.speed_min_mps), c.speed_max_mps)
        u_err = u_d - est.u_mps
        raw_rpm = straight_run_rpm(u_d, k) + c.speed_kp * u_err + c.speed_ki * self._i_speed
        rpm = min(max(raw_rpm, k.rpm_min), k.rpm_max)
        if rpm == raw_rpm:
            self._i_speed += u_err * dt
        self._last = (rpm, rudder)
        return ControlDecision(
            est.t_s,
            rpm,
            rudder,
            ControlStatus.OK,
            True,
            DecisionReason.PERIOD,
            compute_ms=(self.timer() - t0) * 1e3,
            speed_mps=speed,
        )
