"""The emulated vehicle: one REMUS 100's low-level board, in software.

It takes actuator commands and depth requests, advances the physics on the
clock it is given, and produces time-stamped frames: the sensors' readings
and the actuators' actual state.  It knows nothing of the autonomy; the
MAVLink and CAN adapters wrap :meth:`EmulatedVehicle.apply` and the frames
:meth:`EmulatedVehicle.advance_to` returns, and nothing else.

Time is the physics step index times ``dt_s``: sensors sample on whole
multiples of the step, so the same seed and inputs give bit-identical frames
whatever the caller's clock granularity.  Like a real board, it stops the
propeller and centres the rudder when commands stop arriving for
``command_timeout_s``.

The model is planar; the water column is a :class:`DepthState` flag with
timed transitions.  The surface is reached when the autonomy asks (a
DepthRequest: ``surfacing_time_s``, powered) or, once the propeller has
been stopped for want of commands, by the hull's positive buoyancy
(:meth:`EmulatedVehicle.drift_up`: ``buoyant_ascent_time_s``, slower).
The depth state is reported on every change and once a second, as a
board's status is, so an autonomy that starts late learns where it is.

A declared :class:`StuckRudder` (``EmulatorConfig.stuck_rudder``) jams the
rudder: from its start the servo is driven to the stuck angle whatever is
commanded, and holds it.  The actuator frames go on reporting the actual
angle, as the board's servo feedback would, so the autonomy sees the
commanded and the actual angle part; nothing in the frame flags the fault.

After every physics step the board watches for contacts
(:mod:`vehicle_model.contacts`): the hull on or in an obstacle, or another
hull (``hulls``, as the range finder sees them) nearer than ``CONTACT_M``.
Each one is a :class:`~bridge.records.ContactFrame` on the wire when it
begins and again with the once-a-second status while it lasts, and is kept
(once) in :attr:`EmulatedVehicle.contacts`: the ground truth a scorer
counts, and what an operator is told.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from bridge.errors import ConfigError
from bridge.records import (
    CONTACT_REPEAT_S,
    ActuatorCommand,
    ActuatorFrame,
    ContactFrame,
    DepthState,
    DepthStateFrame,
    SensorFrame,
)
from vehicle_model.contacts import ContactWatch, quiet_for_s
from vehicle_model.current import CurrentField
from vehicle_model.dynamics import saturate_command
from vehicle_model.hulls import HullsNow
from vehicle_model.integrate import rk4_step
from vehicle_model.params import VehicleParams
from vehicle_model.sensors import (
    Ahrs,
    AhrsConfig,
    Dvl,
    DvlConfig,
    Gps,
    GpsConfig,
    RangeFinder,
    RangeFinderConfig,
)
from vehicle_model.state import VehicleState
from vehicle_model.world import World

__all__ = ["EmulatedVehicle", "EmulatorConfig", "StuckRudder"]

_STOPPED = np.zeros(2)  # the command after a timeout: propeller stopped, rudder centred
_STOPPED.flags.writeable = False


@dataclass(frozen=True)
class StuckRudder:
    """The rudder jammed at ``angle_rad`` from ``start_s`` on (emulator time, s).

    The servo is driven to the angle at its own rate (the model's rudder time
    constant and rate limit: 30 deg/s for the REMUS 100) and stays there:
    commands are still taken and counted, and have no effect on the rudder.
    """

    start_s: float
    angle_rad: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise ConfigError(f"stuck rudder: start_s must be a finite time >= 0 s, got {self.start_s}")
        if not math.isfinite(self.angle_rad):
            raise ConfigError(f"stuck rudder: angle_rad must be finite, got {self.angle_rad}")


@dataclass(frozen=True)
class EmulatorConfig:
    """Everything about one emulated vehicle that is not the vehicle model itself."""

    origin_lat_deg: float
    origin_lon_deg: float
    dt_s: float = 0.05
    dvl: DvlConfig = field(default_factory=DvlConfig)
    ahrs: AhrsConfig = field(default_factory=AhrsConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)
    range_finder: RangeFinderConfig = field(default_factory=RangeFinderConfig)
    actuator_report_hz: float = 10.0
    surfacing_time_s: float = 15.0
    diving_time_s: float = 15.0
    # A REMUS 100 is trimmed about 0.5 kg light: with the propeller stopped it rises broadside at
    # roughly 0.15-0.2 m/s, so about a minute from a 10 m mission depth.
    buoyant_ascent_time_s: float = 60.0
    mission_depth_m: float = 10.0
    """Where SUBMERGED is, for :attr:`EmulatedVehicle.nominal_depth_m` (scoring only: the plant is planar)."""
    depth_report_hz: float = 1.0
    command_timeout_s: float = 10.0
    stuck_rudder: StuckRudder | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.dt_s <= 0.1:
            raise ConfigError(f"emulator: dt_s must be in (0, 0.1] s for RK4 on this model, got {self.dt_s}")
        for name, t in (
            ("surfacing_time_s", self.surfacing_time_s),
            ("diving_time_s", self.diving_time_s),
            ("buoyant_ascent_time_s", self.buoyant_ascent_time_s),
            ("mission_depth_m", self.mission_depth_m),
            ("command_timeout_s", self.command_timeout_s),
        ):
            if not t >= 0.0:
                raise ConfigError(f"emulator: {name} must be >= 0, got {t}")

    def period_steps(self, name: str, rate_hz: float) -> int:
        """A sensor rate as a whole number of physics steps."""
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise ConfigError(f"emulator: {name} rate must be a finite rate > 0 Hz, got {rate_hz}")
        steps = round(1.0 / (rate_hz * self.dt_s))
        if steps < 1 or not math.isclose(steps * self.dt_s * rate_hz, 1.0, rel_tol=1e-6):
            raise ConfigError(
                f"emulator: {name} rate {rate_hz} Hz is not a whole number of physics steps "
                f"of {self.dt_s} s; choose a rate that divides {1.0 / self.dt_s:g} Hz"
            )
        return steps


class EmulatedVehicle:
    """One vehicle's physics, actuators and sensors on an injected clock."""

    def __init__(
        self,
        params: VehicleParams,
        config: EmulatorConfig,
        world: World,
        current: CurrentField,
        initial: VehicleState,
        seed: int | np.random.SeedSequence,
        hulls: HullsNow | None = None,
    ) -> None:
        """``hulls``: the other vehicles the range finder can see (:mod:`vehicle_model.hulls`); None: none."""
        self.params = params
        self.config = config
        self.world = world
        self.current = current
        self._k = params.coefficients
        self._x: NDArray[np.float64] = initial.to_array()
        self._cmd = saturate_command([initial.rpm, initial.rudder_rad], self._k)
        self._step = 0
        self._last_command_t_s = 0.0
        seeds = (seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)).spawn(4)
        rngs = [np.random.default_rng(s) for s in seeds]
        self.dvl = Dvl(config.dvl, rngs[0])
        self.ahrs = Ahrs(config.ahrs, rngs[1])
        self.gps = Gps(config.gps, config.origin_lat_deg, config.origin_lon_deg, rngs[2])
        self.range_finder = RangeFinder(config.range_finder, world, rngs[3], hulls)
        self._hulls = hulls
        self._watch = ContactWatch()
        self._watch_again_step = 0
        self.contacts: list[ContactFrame] = []
        """Every contact so far, as reported (emulator time)."""
        self._periods = {
            "dvl": config.period_steps("dvl", config.dvl.rate_hz),
            "ahrs": config.period_steps("ahrs", config.ahrs.rate_hz),
            "gps": config.period_steps("gps", config.gps.rate_hz),
            "range_finder": config.period_steps("range_finder", config.range_finder.rate_hz),
            "actuators": config.period_steps("actuators", config.actuator_report_hz),
            "depth_state": config.period_steps("depth_state", config.depth_report_hz),
            "contacts": config.period_steps("contacts", 1.0 / CONTACT_REPEAT_S),
        }
        self.depth_state = DepthState.SUBMERGED
        self._depth_timer_s = self._depth_duration_s = 0.0
        self._pending: list[SensorFrame] = []
        self.commands_rejected = 0
        self.commands_overridden = 0
        """Rudder commands taken while the rudder is stuck that asked for another angle than the stuck one."""
        jam = config.stuck_rudder
        if jam is not None and abs(jam.angle_rad) > self._k.rudder_max_rad + 1e-12:
            raise ConfigError(
                f"stuck rudder: {math.degrees(jam.angle_rad):g} deg is beyond the rudder's travel "
                f"(+-{math.degrees(self._k.rudder_max_rad):g} deg)"
            )
        self._stuck_from_step = math.inf if jam is None else math.ceil(jam.start_s / config.dt_s - 1e-9)
        self._stuck_rad = 0.0 if jam is None else jam.angle_rad

    # ------------------------------------------------------------ inputs

    @property
    def t_s(self) -> float:
        return self._step * self.config.dt_s

    @property
    def state(self) -> VehicleState:
        """The true state (for the simulator's scoring; the autonomy never sees it)."""
        return VehicleState.from_array(self._x)

    @property
    def state_array(self) -> NDArray[np.float64]:
        return self._x.copy()

    @property
    def gps_available(self) -> bool:
        return self.depth_state is DepthState.SURFACED

    @property
    def acoustic_available(self) -> bool:
        """The acoustic modem works submerged; on the surface the vehicle talks by radio."""
        return self.depth_state is DepthState.SUBMERGED

    def apply(self, command: ActuatorCommand) -> bool:
        """Take an actuator command (held until the next one); False if it was refused.

        Non-finite values are refused and counted, never applied: the board
        keeps the previous command.
        """
        if not (math.isfinite(command.rpm) and math.isfinite(command.rudder_rad)):
            self.commands_rejected += 1
            return False
        self._cmd = saturate_command([command.rpm, command.rudder_rad], self._k)
        self._last_command_t_s = self.t_s
        if self.rudder_stuck and float(self._cmd[1]) != self._stuck_rad:
            self.commands_overridden += 1
        return True

    @property
    def rudder_stuck(self) -> bool:
        """Whether the declared stuck rudder holds the rudder now."""
        return self._step >= self._stuck_from_step

    @property
    def nominal_depth_m(self) -> float:
        """Depth (m, down) as the depth state implies it: the mission depth, 0 at the surface, linear between.

        The planar plant has no heave; this is the water column the flag stands for, so that a scorer
        can tell two vehicles one above the other from two at one depth.
        """
        state, full = self.depth_state, self.config.mission_depth_m
        if state is DepthState.SUBMERGED:
            return full
        if state is DepthState.SURFACED:
            return 0.0
        left = self._depth_timer_s / self._depth_duration_s if self._depth_duration_s > 0.0 else 0.0
        return full * left if state is DepthState.SURFACING else full * (1.0 - left)

    def request_surface(self) -> None:
        if self.depth_state in (DepthState.SUBMERGED, DepthState.DIVING):
            self._set_depth_state(DepthState.SURFACING, self.config.surfacing_time_s)

    def drift_up(self) -> None:
        """The propeller stopped for want of commands: positive buoyancy takes the vehicle up, slowly.

        The same end as a surface request, without the thrust that makes the powered ascent quick;
        the planar model has no buoyancy of its own, so the board calls this when it gives up.
        """
        if self.depth_state in (DepthState.SUBMERGED, DepthState.DIVING):
            self._set_depth_state(DepthState.SURFACING, self.config.buoyant_ascent_time_s)

    def request_dive(self) -> None:
        if self.depth_state in (DepthState.SURFACED, DepthState.SURFACING):
            self._set_depth_state(DepthState.DIVING, self.config.diving_time_s)

    # ------------------------------------------------------------ time

    def advance_to(self, t_s: float) -> list[SensorFrame]:
        """Step the physics up to t_s (whole steps) and return the frames produced."""
        dt = self.config.dt_s
        target_step = math.floor(t_s / dt + 1e-9)
        while self._step < target_step:
            self._physics_step()
            self._sample_sensors()
        frames, self._pending = self._pending, []
        return frames

    def _physics_step(self) -> None:
        dt = self.config.dt_s
        t = self.t_s
        if t - self._last_command_t_s >= self.config.command_timeout_s:
            self._cmd = _STOPPED
        cmd = self._cmd
        if self._step >= self._stuck_from_step:  # the servo drives to the stuck angle, whatever is asked
            cmd = np.array([cmd[0], self._stuck_rad])
        self._x = rk4_step(self._x, cmd, dt, self._k, self.current, t)
        self._step += 1
        self._watch_contacts()
        if self.depth_state in (DepthState.SURFACING, DepthState.DIVING):
            self._depth_timer_s -= dt
            if self._depth_timer_s <= 1e-9:
                done = DepthState.SURFACED if self.depth_state is DepthState.SURFACING else DepthState.SUBMERGED
                self._set_depth_state(done, 0.0)

    def _watch_contacts(self) -> None:
        # Far from everything, no contact can begin for a while (quiet_for_s): looking at every 50 ms step
        # was a tenth of a lockstep run's time.
        if self._step < self._watch_again_step:
            return
        n, e = float(self._x[0]), float(self._x[1])
        clearance = float(self.world.clearance_m([[n, e]])[0]) if len(self.world) else math.inf
        others = np.empty((0, 4)) if self._hulls is None else self._hulls()
        near = [(int(h[3]), math.hypot(h[0] - n, h[1] - e)) for h in others if h.shape[0] > 3]
        for frame in self._watch.update(self.t_s, clearance, near):
            self.contacts.append(frame)
            self._pending.append(frame)
        nearest = min((d for _, d in near), default=math.inf)
        self._watch_again_step = self._step + max(1, int(quiet_for_s(clearance, nearest) / self.config.dt_s))

    def _set_depth_state(self, state: DepthState, duration_s: float) -> None:
        self.depth_state = state
        self._depth_timer_s = self._depth_duration_s = duration_s
        self._pending.append(DepthStateFrame(self.t_s, state))
        if duration_s <= 0.0 and state in (DepthState.SURFACING, DepthState.DIVING):
            done = DepthState.SURFACED if state is DepthState.SURFACING else DepthState.SUBMERGED
            self._set_depth_state(done, 0.0)

    def _due(self, name: str) -> bool:
        return self._step % self._periods[name] == 0

    def _sample_sensors(self) -> None:
        t, x = self.t_s, self._x
        out = self._pending
        if self._due("actuators"):
            out.append(ActuatorFrame(t, float(x[6]), float(x[7])))
        if self._due("ahrs") and (f := self.ahrs.sample(t, x)) is not None:
            out.append(f)
        if self._due("dvl"):
            current_ne = self.current.velocity_ne_at(float(x[0]), float(x[1]), t)
            if (d := self.dvl.sample(t, x, current_ne)) is not None:
                out.append(d)
        if self._due("gps") and self.gps_available and (g := self.gps.sample(t, x)) is not None:
            out.append(g)
        if self._due("range_finder") and (r := self.range_finder.sample(t, x)) is not None:
            out.append(r)
        if self._due("depth_state"):
            out.append(DepthStateFrame(t, self.depth_state))
        if self._due("contacts"):
            out.extend(ContactFrame(t, key, depth) for key, depth in self._watch.touching.items())
