"""The emulated board: an :class:`EmulatedVehicle` behind the board's side of its wires.

A thin adapter.  Each :meth:`EmulatedBoard.step` polls every wire (MAVLink,
CAN, whatever implements :class:`~bridge.board.BoardSideWire`), hands what
arrived to the emulator's own interface (``apply``, ``request_surface`` /
``request_dive``), advances the emulator to the step's time and publishes the
frames it produced on every wire, which each encode the kinds they carry.
The sensors' rates are the emulator's; the wires add nothing but bytes.

Like a real board it fails safe on its own: when no actuator command has
arrived for longer than ``command_timeout_s`` (1 s) it commands zero thrust
and the rudder neutral, and reports :attr:`ActuatorFault.COMMAND_TIMEOUT` in
every actuator frame until commands resume.  The emulator's own, longer
timeout (10 s) stays underneath as the board's last resort.

Having been commanded, it then gives the vehicle up to its positive
buoyancy (:meth:`EmulatedVehicle.drift_up`): with the propeller stopped a
REMUS 100, trimmed light, rises to the surface in about a minute, out of the
way of the vehicles still flying at depth, where its GPS and radio can be
reached.  That is the same end as the autonomy's own ABORT (surface, thrust
zero).  A board nobody has commanded yet (just powered up, the autonomy
still starting) only holds thrust zero: the vehicle is at rest where it was
launched.  It goes on publishing its sensors, so a restarted daemon learns
where the vehicle is (its depth state once a second) and takes it over,
diving back if it has come up.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Sequence

from bridge.board import BoardSideWire
from bridge.errors import InputError
from bridge.records import (
    ActuatorCommand,
    ActuatorFault,
    ActuatorFrame,
    ActuatorLimits,
    AutonomyHeartbeat,
    BoardInput,
    DepthRequest,
    SensorFrame,
)
from vehicle_model.emulator import EmulatedVehicle
from vehicle_model.params import ModelCoefficients

__all__ = ["EmulatedBoard", "actuator_limits"]


def actuator_limits(coefficients: ModelCoefficients) -> ActuatorLimits:
    """This vehicle's actuator range, as the wires take it."""
    return ActuatorLimits(coefficients.rpm_min, coefficients.rpm_max, coefficients.rudder_max_rad)


class EmulatedBoard:
    """The emulator answering on the board's wires, with the board's command timeout.

    ``counters``: ``commands`` (applied), ``commands_refused`` (by the
    emulator), ``depth_requests``, ``heartbeats`` and ``command_timeouts``
    (each time the board fell back to the safe state).
    """

    def __init__(
        self,
        emulator: EmulatedVehicle,
        wires: Sequence[BoardSideWire],
        command_timeout_s: float = 1.0,
    ) -> None:
        if not command_timeout_s > 0.0:
            raise InputError(f"EmulatedBoard: command_timeout_s must be > 0, got {command_timeout_s}")
        self.emulator = emulator
        self.wires = tuple(wires)
        self.command_timeout_s = command_timeout_s
        self.counters: Counter[str] = Counter()
        self.last_heartbeat: AutonomyHeartbeat | None = None
        # The timer starts at power-up: a board nobody talks to reaches the safe state too.
        self._last_command_t_s = emulator.t_s
        self._timed_out = False
        self._commanded = False

    @property
    def timed_out(self) -> bool:
        """True while the board holds the safe state for want of commands."""
        return self._timed_out

    def step(self, t_s: float) -> list[SensorFrame]:
        """Take every wire's input, advance the emulator to ``t_s`` (board clock, s), publish; the frames published."""
        for wire in self.wires:
            for message in wire.poll():
                self._take(message, t_s)
        if not self._timed_out and t_s - self._last_command_t_s > self.command_timeout_s:
            self._timed_out = True
            self.counters["command_timeouts"] += 1
            self.emulator.apply(ActuatorCommand(t_s, 0.0, 0.0))
            if self._commanded:
                self.emulator.drift_up()
        frames = self.emulator.advance_to(t_s)
        if self._timed_out:
            frames = [_with_timeout(f) for f in frames]
        for wire in self.wires:
            wire.publish(frames)
        return frames

    def _take(self, message: BoardInput, t_s: float) -> None:
        if isinstance(message, ActuatorCommand):
            if self.emulator.apply(message):
                self.counters["commands"] += 1
                self._last_command_t_s = t_s
                self._timed_out = False
                self._commanded = True
            else:
                self.counters["commands_refused"] += 1
        elif isinstance(message, DepthRequest):
            self.counters["depth_requests"] += 1
            if message.surface:
                self.emulator.request_surface()
            else:
                self.emulator.request_dive()
        elif isinstance(message, AutonomyHeartbeat):
            self.counters["heartbeats"] += 1
            self.last_heartbeat = message

    def close(self) -> None:
        for wire in self.wires:
            wire.close()


def _with_timeout(frame: SensorFrame) -> SensorFrame:
    if isinstance(frame, ActuatorFrame):
        return dataclasses.replace(frame, faults=frame.faults | ActuatorFault.COMMAND_TIMEOUT)
    return frame
