"""The vehicle daemon's config file (``/etc/rasauv/vehicle-<id>.toml``), loaded and validated once.

Read through :func:`bridge.tomlconfig.load_toml` like every config of the
project: an unknown key, a wrong type or a bad value is a
:class:`~bridge.errors.ConfigError` naming the file and the key
(``[failsafe.geofence_lat_lon_deg]``), and the result is frozen.  Files the
config names (vehicle file, DBC, Zenoh config, signing key) are checked at
load, so a daemon that starts has every file it needs.  Relative paths are
relative to the config file's directory; a path left out (``None``) means
the package default, resolved where the daemon opens it.

The links reuse the sections their own modules define, so that the daemon,
the emulator and the tests share one schema per wire:

- ``[board]`` is :class:`bridge.board.BoardLinkConfig`: ``sensors`` and
  ``actuators`` each name a wire (``"mavlink"`` or ``"can"``, both
  ``"mavlink"`` by default), ``[board.mavlink]`` its UDP ``bind``/``peer`` as
  HOST:PORT, ``[board.can]`` the python-can ``interface`` and ``channel``
  and an optional ``dbc``;
- ``[gcs]`` is :class:`bridge.mavlink.gcs.GcsLinkConfig`: ``bind``/``peer``
  and an optional ``signing_key_file`` (a TOML file with ``passphrase`` or
  ``key_hex``, :mod:`bridge.mavlink.signing`), which must exist, parse and
  be readable by no one but its owner and group;
- ``[acoustic.zenoh]`` is :class:`bridge.acoustic.ZenohLinkConfig` (mode,
  ``config_file``, ``listen``, ``connect``); its fleet is the top-level
  ``fleet``, which prefixes every key expression (``rasauv/<fleet>/acoustic/...``).

Example (``config/daemon/vehicle-1.toml`` is a complete one)::

    vehicle_id = 1
    fleet = "loopback"
    fleet_ids = [1, 2, 3]
    # vehicle_file = "remus100.toml"     # default: the package's REMUS 100
    # table_dir = "/var/lib/rasauv/tables/remus100"   # default: the package's

    [board.mavlink]
    peer = "127.0.0.1:14601"
    [gcs]
    bind = "127.0.0.1:14561"
    [acoustic.zenoh]
    config_file = "../zenoh/peer.json5"
    connect = ["tcp/127.0.0.1:7447"]
    [mission]
    file = "../scenarios/paper-fig6.toml"
    epoch_utc = 2026-06-01T09:00:00Z
    autostart = true
    [failsafe]
    geofence_lat_lon_deg = [[41.180, -8.710], [41.180, -8.690], [41.190, -8.690], [41.190, -8.710]]
    [log]
    directory = "/var/log/rasauv/vehicle-1"
    [state]
    directory = "/var/lib/rasauv/vehicle-1"

``[mission]`` is :class:`MissionConfig`: the mission file (the scenario
schema of ``config/scenarios/README.md``: origin, path, formation, surfacings,
the vehicles' start poses), the mission epoch (UTC, the zero of mission time
the fleet shares) and whether the mission starts on its own at the epoch or
waits for the ground station (ARM, then MISSION_START).  A fleet needs the
epoch: the times its vehicles exchange are mission times.

The geofence is in latitude and longitude (degrees), not in metres from a
mission origin: the origin comes with each mission (the ground station's
upload), and a fence that moved with it would fence nothing.
:meth:`FailsafeConfig.geofence_ne_m` puts it in a mission's local frame.
"""

from __future__ import annotations

import math
import stat
from datetime import datetime
from pathlib import Path
from typing import Annotated

from pydantic import Field, ValidationInfo, field_validator, model_validator

from autonomy.vehicle.failsafe import FailsafeLimits
from bridge.acoustic.transport import ZenohLinkConfig, tx_key
from bridge.board import BoardLinkConfig
from bridge.errors import ConfigError
from bridge.mavlink.gcs import GcsLinkConfig
from bridge.mavlink.mission import MissionGeometry
from bridge.mavlink.signing import load_signing_key
from bridge.tomlconfig import FileSection, load_toml
from bridge.transport import parse_udp_address

__all__ = [
    "AcousticConfig",
    "DaemonConfig",
    "DirectoryConfig",
    "FailsafeConfig",
    "MissionConfig",
    "RatesConfig",
    "load_daemon_config",
    "simple_polygon_problem",
]

VehicleId = Annotated[int, Field(ge=1, le=15)]
"""1..15: the acoustic frame's 4-bit source id (0 is nobody)."""
Seconds = Annotated[float, Field(gt=0.0, le=7 * 86400.0, allow_inf_nan=False)]
LatLonDeg = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2, max_length=2)]


class RatesConfig(FileSection):
    """``[rates]``: how often the daemon does what, in Hz (or s)."""

    estimator_hz: Annotated[float, Field(gt=0.0, le=100.0, allow_inf_nan=False)] = 20.0
    """The loop's tick: frames into the EKF, the automaton, the controller's tube check.
    The board sends at 10-20 Hz."""
    telemetry_hz: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] = 2.0
    """The daemon's status (systemd STATUS line, log summary); 1-4 Hz is the intended range.
    The ground station's streams have their own rates in ``[gcs.rates]``."""
    controller_period_s: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] | None = None
    """Between two lookups of the controller; None: the controller's own period (the tables' Delta)."""

    def controller_period(self, delta_s: float) -> float:
        """The period to re-plan at: the override, or the controller's ``delta_s``."""
        return self.controller_period_s if self.controller_period_s is not None else delta_s


class FailsafeConfig(FileSection):
    """``[failsafe]``: how long each fault may last before the daemon acts (s), and where the vehicle may be.

    What the daemon does on each (ABORT is: surface, zero thrust, fins
    neutral, DESIGN 5.8) is its own; these are the limits, each with the
    default below.
    """

    board_silent_s: Seconds = 2.0
    """No frame at all from the board for this long: ABORT.  The board sends at 10-20 Hz, and its own
    command timeout (1 s in the emulator) has already stopped the propeller by then."""
    actuator_stale_s: Seconds = 2.0
    """The actuators' actual state older than this is stale: the command is not known to be applied; ABORT.
    Twenty missed reports at the board's 10 Hz: an abort ends the mission, and one UDP hiccup must not."""
    rudder_mismatch_deg: Annotated[float, Field(gt=0.0, le=45.0, allow_inf_nan=False)] = 8.0
    rudder_mismatch_s: Seconds = 5.0
    """The rudder reported more than ``rudder_mismatch_deg`` from its command for this long without a
    break: stuck (a servo slews a full step in well under a second); ABORT."""
    estimator_degraded_max_s: Seconds = 60.0
    """The EKF DEGRADED (a needed sensor stale, or position sigma over its bound) this long: surface for a fix."""
    acoustic_silent_loiter_s: Seconds = 120.0
    """No neighbour heard this long: LOITER.  Beyond the coordinator's 90 s liveness timeout, so a merely
    lossy link (a NAV every 10-30 s at 80 bps) hands coordination over before the vehicle stops."""
    acoustic_silent_surface_s: Seconds = 600.0
    """No neighbour heard this long: surface (and call home).  Must exceed ``acoustic_silent_loiter_s``."""
    mission_max_s: Seconds = 4 * 3600.0
    """A mission running this long is ended (RECOVERY): half a REMUS 100's 8-10 h endurance."""
    infeasible_max_s: Seconds = 10.0
    """The controller in its safe stop (nothing keeps even the hard floor) this long without a break: a declared
    stop, recorded and reported; the safe stop keeps holding the vehicle clear (never ABORT: no fault)."""
    geofence_lat_lon_deg: list[LatLonDeg] | None = None
    """A simple polygon of [latitude, longitude] degrees (WGS-84), >= 3 vertices, the closing edge implicit
    (a last vertex equal to the first is dropped); leaving it: ABORT.  None: no fence (the mission's own
    distance limit still holds)."""

    @field_validator("geofence_lat_lon_deg")
    @classmethod
    def _a_simple_polygon(cls, value: list[list[float]] | None) -> list[list[float]] | None:
        if value is None:
            return None
        if len(value) > 1 and value[0] == value[-1]:
            value = value[:-1]
        for i, (lat, lon) in enumerate(value):
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                raise ValueError(f"vertex {i} [{lat}, {lon}]: expected [latitude -90..90, longitude -180..180]")
        problem = simple_polygon_problem([(lat, lon) for lat, lon in value])
        if problem is not None:
            raise ValueError(f"expected a simple polygon of [latitude, longitude] vertices: {problem}")
        return value

    @model_validator(mode="after")
    def _surface_after_loiter(self) -> FailsafeConfig:
        if self.acoustic_silent_surface_s <= self.acoustic_silent_loiter_s:
            raise ValueError(
                f"acoustic_silent_surface_s ({self.acoustic_silent_surface_s:g}) must exceed "
                f"acoustic_silent_loiter_s ({self.acoustic_silent_loiter_s:g}): the vehicle loiters first"
            )
        return self

    def limits(self, origin_lat_deg: float, origin_lon_deg: float) -> FailsafeLimits:
        """The vehicle loop's limits (:class:`~autonomy.vehicle.failsafe.FailsafeLimits`) for a mission origin."""
        return FailsafeLimits(
            board_silent_s=self.board_silent_s,
            actuator_stale_s=self.actuator_stale_s,
            rudder_mismatch_rad=math.radians(self.rudder_mismatch_deg),
            rudder_mismatch_s=self.rudder_mismatch_s,
            estimator_degraded_max_s=self.estimator_degraded_max_s,
            acoustic_silent_loiter_s=self.acoustic_silent_loiter_s,
            acoustic_silent_surface_s=self.acoustic_silent_surface_s,
            mission_max_s=self.mission_max_s,
            infeasible_max_s=self.infeasible_max_s,
            geofence_ne_m=self.geofence_ne_m(origin_lat_deg, origin_lon_deg),
        )

    def geofence_ne_m(self, origin_lat_deg: float, origin_lon_deg: float) -> tuple[tuple[float, float], ...] | None:
        """The fence in the local NED frame of a mission origin: (north, east) m per vertex; None without one."""
        if self.geofence_lat_lon_deg is None:
            return None
        geometry = MissionGeometry(origin_lat_deg, origin_lon_deg)
        return tuple(geometry.to_ned(lat, lon) for lat, lon in self.geofence_lat_lon_deg)


class AcousticConfig(FileSection):
    """``[acoustic]``: the modem's link figures (as a scenario's ``[comms]``) and ``[acoustic.zenoh]``."""

    zenoh: ZenohLinkConfig = ZenohLinkConfig()
    bitrate_bps: Annotated[float, Field(gt=0.0, le=100_000.0, allow_inf_nan=False)] = 80.0
    frame_bytes: Annotated[int, Field(ge=8, le=4096)] = 32
    max_range_m: Annotated[float, Field(gt=0.0, le=100_000.0, allow_inf_nan=False)] = 1500.0
    """Sizes the TDMA slot's guard for the propagation delay."""


class MissionConfig(FileSection):
    """``[mission]``: what the vehicle flies, from when, and who starts it.

    ``epoch_utc`` is a TOML date-time with its zone (``2026-06-01T09:00:00Z``): mission time
    is UTC seconds since it on every vehicle of the fleet (the NAV frames' times, the
    surfacings' ``at_s``, the loiter's phase), so a fleet of more than one vehicle must set it,
    the same on every vehicle.  A lone vehicle may leave it out: its epoch is then the instant
    its mission starts (and a restarted daemon takes it from its snapshot).  ``autostart``:
    start at the epoch (at once without one) without an operator; False: wait for the ground
    station to ARM and send MISSION_START (as ArduSub waits to be armed), which with an epoch
    still in the future starts the mission at the epoch.
    """

    file: Annotated[str, Field(min_length=1)]
    """The mission: a scenario file (schema 1); the sea's sections (obstacles, current, expect) are ignored."""
    epoch_utc: datetime | None = None
    autostart: bool = False

    @field_validator("epoch_utc")
    @classmethod
    def _with_its_zone(cls, value: datetime | None) -> datetime | None:
        if value is not None and value.utcoffset() is None:
            raise ValueError(
                f"expected a date-time with its zone, e.g. {value.isoformat()}Z (UTC): a local time differs "
                "from vehicle to vehicle"
            )
        return value


class DirectoryConfig(FileSection):
    """``[log]`` or ``[state]``: a directory the daemon writes (created at start if absent)."""

    directory: Annotated[str, Field(min_length=1)]


class DaemonConfig(FileSection):
    """One vehicle's daemon: who it is, its wires, its rates and limits, where it writes."""

    vehicle_id: VehicleId
    fleet: str
    """The fleet's name: 1..64 of A-Z a-z 0-9 _ -; the prefix of its Zenoh keys (``rasauv/<fleet>/...``)."""
    fleet_ids: Annotated[list[VehicleId], Field(min_length=1)]
    """Every vehicle of the fleet, this one included: the TDMA slots and the formation's slots."""
    vehicle_file: str | None = None
    """The vehicle parameter file; None: the package default."""
    table_dir: str | None = None
    """The built look-up tables; None: the package default (``$RASAUV_TABLES`` under systemd)."""
    board: BoardLinkConfig
    gcs: GcsLinkConfig
    acoustic: AcousticConfig = AcousticConfig()
    rates: RatesConfig = RatesConfig()
    failsafe: FailsafeConfig = FailsafeConfig()
    mission: MissionConfig
    log: DirectoryConfig
    state: DirectoryConfig
    path: Path = Field(exclude=True)
    """The file this was read from (set by the loader, not the file)."""

    @field_validator("fleet")
    @classmethod
    def _a_key_safe_name(cls, value: str) -> str:
        tx_key(value, 1)  # the one rule for what a key expression may hold; a ConfigError is a ValueError
        return value

    @field_validator("board")
    @classmethod
    def _udp_addresses(cls, value: BoardLinkConfig) -> BoardLinkConfig:
        if value.mavlink is not None:
            if value.mavlink.bind is None and value.mavlink.peer is None:
                raise ValueError("[board.mavlink] needs a peer (the board's address), a bind, or both")
            for what in ("bind", "peer"):
                text = getattr(value.mavlink, what)
                if text is not None:
                    parse_udp_address(text, f"board.mavlink.{what}")  # a ConfigError is a ValueError
        return value

    @field_validator("fleet_ids")
    @classmethod
    def _the_fleet_has_this_vehicle(cls, value: list[int], info: ValidationInfo) -> list[int]:
        if len(set(value)) != len(value):
            raise ValueError(f"expected distinct vehicle ids, got {value}")
        own = info.data.get("vehicle_id")
        if own is not None and own not in value:
            raise ValueError(f"expected the fleet to include vehicle_id {own}, got {value}")
        return value

    @field_validator("acoustic")
    @classmethod
    def _one_fleet_name(cls, value: AcousticConfig, info: ValidationInfo) -> AcousticConfig:
        fleet = info.data.get("fleet")
        if "fleet" in value.zenoh.model_fields_set and fleet is not None and value.zenoh.fleet != fleet:
            raise ValueError(
                f"[acoustic.zenoh] fleet {value.zenoh.fleet!r} differs from the top-level fleet {fleet!r}; "
                "leave it out (the top-level one is used)"
            )
        return value

    @model_validator(mode="after")
    def _a_fleet_shares_its_clock(self) -> DaemonConfig:
        if self.mission.epoch_utc is None and len(self.fleet_ids) > 1:
            raise ValueError(
                f"[mission] epoch_utc is required in a fleet of {len(self.fleet_ids)} vehicles: their NAV times, "
                "surfacings and loiter phase are mission times, the same clock on every vehicle only with the same "
                "epoch (e.g. epoch_utc = 2026-06-01T09:00:00Z, the mission's planned start)"
            )
        return self

    # ------------------------------------------------------------------ paths, resolved

    def resolve(self, text: str) -> Path:
        """A path from the file: absolute as given, relative to the config file's directory otherwise."""
        p = Path(text)
        return p if p.is_absolute() else (self.path.parent / p).resolve()

    @property
    def vehicle_path(self) -> Path | None:
        return None if self.vehicle_file is None else self.resolve(self.vehicle_file)

    @property
    def table_path(self) -> Path | None:
        return None if self.table_dir is None else self.resolve(self.table_dir)

    @property
    def mission_path(self) -> Path:
        return self.resolve(self.mission.file)

    @property
    def log_dir(self) -> Path:
        return self.resolve(self.log.directory)

    @property
    def state_dir(self) -> Path:
        return self.resolve(self.state.directory)

    @property
    def signing_key_path(self) -> Path | None:
        return None if self.gcs.signing_key_file is None else self.resolve(self.gcs.signing_key_file)

    def board_link(self) -> BoardLinkConfig:
        """``[board]`` with its DBC path resolved, for :func:`bridge.board.open_board_link`."""
        can = self.board.can
        if can is None or can.dbc is None:
            return self.board
        return self.board.model_copy(update={"can": can.model_copy(update={"dbc": str(self.resolve(can.dbc))})})

    def gcs_link(self) -> GcsLinkConfig:
        """``[gcs]`` with its key file resolved, for :meth:`bridge.mavlink.gcs.GroundStationLink.from_config`."""
        key = self.signing_key_path
        return self.gcs if key is None else self.gcs.model_copy(update={"signing_key_file": str(key)})

    def zenoh_link(self) -> ZenohLinkConfig:
        """``[acoustic.zenoh]`` with the fleet and a resolved config file, for ``open_zenoh_session``."""
        zenoh = self.acoustic.zenoh
        update: dict[str, object] = {"fleet": self.fleet}
        if zenoh.config_file is not None:
            update["config_file"] = str(self.resolve(zenoh.config_file))
        return zenoh.model_copy(update=update)


def load_daemon_config(path: Path | str) -> DaemonConfig:
    """Read and validate a daemon config and check the files it names; a ConfigError names the file and the key."""
    path = Path(path).resolve()
    config = load_toml(path, DaemonConfig, "daemon config", extra={"path": path})
    _check_files(config)
    return config


def _check_files(config: DaemonConfig) -> None:
    where = config.path
    named = [("vehicle_file", config.vehicle_path), ("mission.file", config.mission_path)]
    if config.board.can is not None and config.board.can.dbc is not None:
        named.append(("board.can.dbc", config.resolve(config.board.can.dbc)))
    zenoh_file = config.acoustic.zenoh.config_file
    named.append(("acoustic.zenoh.config_file", None if zenoh_file is None else config.resolve(zenoh_file)))
    for key, file in named:
        if file is not None and not file.is_file():
            raise ConfigError(f"{where}: [{key}] file not found: {file}")
    key_path = config.signing_key_path
    if key_path is not None:
        _check_key_file(where, key_path)


def _check_key_file(where: Path, key_path: Path) -> None:
    """The signing key: present, a valid key file, and not readable by others (it authenticates commands)."""
    try:
        mode = key_path.stat().st_mode
    except FileNotFoundError:
        raise ConfigError(f"{where}: [gcs.signing_key_file] file not found: {key_path}") from None
    except OSError as exc:
        raise ConfigError(f"{where}: [gcs.signing_key_file] cannot read {key_path}: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        raise ConfigError(f"{where}: [gcs.signing_key_file] not a file: {key_path}")
    if mode & stat.S_IRWXO:
        raise ConfigError(
            f"{where}: [gcs.signing_key_file] {key_path} is accessible to every user (mode {stat.S_IMODE(mode):04o}); "
            f"anyone who reads it can command the vehicle: chmod 0640 (or 0600) it"
        )
    try:
        load_signing_key(key_path)
    except ConfigError as exc:
        raise ConfigError(f"{where}: [gcs.signing_key_file] not a valid key file:\n  {exc}") from None


# ------------------------------------------------------------------ polygons


def _orientation(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> float:
    """Twice the signed area of the triangle abc: > 0 counter-clockwise, 0 collinear."""
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _on_segment(a: tuple[float, float], b: tuple[float, float], p: tuple[float, float]) -> bool:
    """p, collinear with ab, lies within its bounding box (so on the segment)."""
    return min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= p[1] <= max(a[1], b[1])


def _segments_meet(
    p1: tuple[float, float], p2: tuple[float, float], q1: tuple[float, float], q2: tuple[float, float]
) -> bool:
    """Closed segments p1p2 and q1q2 share a point (touching counts)."""
    d1, d2 = _orientation(q1, q2, p1), _orientation(q1, q2, p2)
    d3, d4 = _orientation(p1, p2, q1), _orientation(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0) and d1 != 0 and d2 != 0) and ((d3 > 0) != (d4 > 0) and d3 != 0 and d4 != 0):
        return True
    return (
        (d1 == 0 and _on_segment(q1, q2, p1))
        or (d2 == 0 and _on_segment(q1, q2, p2))
        or (d3 == 0 and _on_segment(p1, p2, q1))
        or (d4 == 0 and _on_segment(p1, p2, q2))
    )


def _folds_back(shared: tuple[float, float], p: tuple[float, float], q: tuple[float, float]) -> bool:
    """Edges shared-p and shared-q lie on one line on the same side of ``shared``: they overlap."""
    u = (p[0] - shared[0], p[1] - shared[1])
    v = (q[0] - shared[0], q[1] - shared[1])
    cross = u[0] * v[1] - u[1] * v[0]
    dot = u[0] * v[0] + u[1] * v[1]
    return abs(cross) <= 1e-9 * math.hypot(*u) * math.hypot(*v) and dot > 0.0


def _local_m(vertices: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Latitude/longitude -> metres north/east of the first vertex (equirectangular: exact enough to test shape)."""
    lat0, lon0 = vertices[0]
    m_per_deg = math.pi * 6_371_000.0 / 180.0
    scale = math.cos(math.radians(lat0))
    return [((lat - lat0) * m_per_deg, (lon - lon0) * m_per_deg * scale) for lat, lon in vertices]


def simple_polygon_problem(vertices_lat_lon_deg: list[tuple[float, float]]) -> str | None:
    """Why these vertices are not a simple polygon (None if they are): what a geofence must be.

    Simple: at least 3 vertices, no vertex repeated, a non-zero area, and no
    two edges meeting except neighbours at their shared vertex (so no
    crossing, touching or folding back).  Not across the antimeridian
    (longitudes spanning over 180 degrees).  O(n^2) in the vertices: a fence
    has tens.
    """
    n = len(vertices_lat_lon_deg)
    if n < 3:
        return f"at least 3 vertices, got {n}"
    lons = [lon for _, lon in vertices_lat_lon_deg]
    if max(lons) - min(lons) > 180.0:
        return "longitudes span more than 180 degrees (a fence across the antimeridian is not supported)"
    if len(set(vertices_lat_lon_deg)) != n:
        return "a vertex is repeated"
    pts = _local_m(vertices_lat_lon_deg)
    edges = [(pts[i], pts[(i + 1) % n]) for i in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            adjacent = j == i + 1 or (i == 0 and j == n - 1)
            a, b = edges[i]
            c, d = edges[j]
            if adjacent:
                # Neighbours share one vertex; they must not overlap beyond it (a spike folding back).
                shared, p, q = (b, a, d) if j == i + 1 else (a, b, c)
                if _folds_back(shared, p, q):
                    return f"edges {i} and {j} fold back onto each other"
                continue
            if _segments_meet(a, b, c, d):
                return f"edges {i} and {j} cross or touch (vertices {i}-{(i + 1) % n} and {j}-{(j + 1) % n})"
    twice_area = sum(_orientation((0.0, 0.0), pts[i], pts[(i + 1) % n]) for i in range(n))
    if abs(twice_area) < 2.0:  # under 1 m^2: collinear vertices
        return "its area is zero (collinear vertices)"
    return None
