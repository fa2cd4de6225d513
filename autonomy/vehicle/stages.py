"""The two stages of a vehicle's tick that need nothing of its mission: navigation and steering.

::

    board frames -> estimator -> estimate                               (take_frames: step 1 of the loop)
    estimate + reference + context -> controller -> command to the board  (steer: step 6)

:class:`~autonomy.vehicle.loop.VehicleLoop` runs them with the mission
(obstacle map, automaton, formation) in between.  The benchmarks that fly one
vehicle on a fixed path (``rasauv bench control``, ``rasauv bench ekf``) and
the tests' closed loops run them alone, on an emulated vehicle's port: what
they measure is what the vehicle's own loop does with its frames and its
decisions, not a copy of it that may drift from it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

from autonomy.control.types import NO_CONTEXT, ContextSource, ControlDecision, Reference
from autonomy.estimation.ekf import EkfConfig, Health, NavigationEkf
from autonomy.flightlog.topics import VehicleLog
from autonomy.records import Estimate
from bridge.board import BoardWire
from bridge.records import ActuatorCommand, SensorFrame
from vehicle_model import ModelCoefficients

__all__ = ["Estimator", "Steering", "launch_ekf", "log_step", "steer", "take_frames"]


class Estimator(Protocol):
    """Frames in, an estimate out: the navigation EKF, or a benchmark's stand-in for it (the truth)."""

    def process(self, frame: SensorFrame) -> object: ...

    def estimate(self) -> Estimate: ...

    def health(self) -> Health | None: ...


class Steering(Protocol):
    """What steps on an estimate and a reference: every controller, and a benchmark's heading hold."""

    def step(self, est: Estimate, reference: Reference, context: ContextSource = NO_CONTEXT) -> ControlDecision: ...


def launch_ekf(
    k: ModelCoefficients,
    origin_lat_deg: float,
    origin_lon_deg: float,
    pose: tuple[float, float, float],
    clock: Callable[[], float],
    speed_mps: float = 0.0,
) -> NavigationEkf:
    """The navigation EKF started at t = 0 s from the launch pose (north m, east m, heading rad).

    ``speed_mps``: the surge it starts with (0: a vehicle launched at rest);
    ``clock``: the loop's time (s), for the sensors' timeouts.  The origin is
    the mission's geodetic origin (deg), which GPS fixes are placed against.
    """
    ekf = NavigationEkf(k, EkfConfig(origin_lat_deg=origin_lat_deg, origin_lon_deg=origin_lon_deg), clock=clock)
    x0, y0, psi0 = pose
    ekf.initialise(0.0, x0, y0, psi0, speed_mps)
    return ekf


def take_frames(
    estimator: Estimator,
    frames: Sequence[SensorFrame],
    after_each: Callable[[SensorFrame], None] | None = None,
) -> Estimate:
    """Step 1: the board's frames, oldest first, into the estimator; its estimate once all are in.

    ``after_each`` sees each frame once the estimator has taken it: the loop's
    obstacle map places a range return with the estimate *at* that return, not
    at the end of the batch.
    """
    for frame in frames:
        estimator.process(frame)
        if after_each is not None:
            after_each(frame)
    return estimator.estimate()


def steer(
    controller: Steering,
    t_s: float,
    est: Estimate,
    reference: Reference,
    context: ContextSource,
    board: BoardWire,
) -> tuple[ControlDecision, ActuatorCommand]:
    """Step 6: the controller's decision on the estimate -> the actuator command at ``t_s``, sent to the board.

    ``context`` may be a callable: a controller builds it only when it re-plans.
    """
    decision = controller.step(est, reference, context)
    command = ActuatorCommand(t_s, decision.rpm, decision.rudder_rad)
    board.send(command)
    return decision, command


def log_step(
    log: VehicleLog,
    est: Estimate,
    health: Health | None,
    decision: ControlDecision | None,
    command: ActuatorCommand,
) -> None:
    """The tick's estimate, decision (None: the loop coasted, no controller ran) and command, in that order.

    One writer for the loop and the benchmarks, so a flight log reads (and
    ``rasauv log summary`` counts) the same whoever flew it.
    """
    log.log_estimate(est, health)
    if decision is not None:
        log.log_decision(decision)
    log.log_command(command)
