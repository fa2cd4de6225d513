"""The vehicle's flight-log topics, and the payload of each of our records.

Frames: our records are north-east (``x_m`` north, ``y_m`` east, heading
clockwise from north), and the ``rasauv.*`` payloads keep them so.  The
Foxglove topics (``/pose``, ``/obstacles``) are in the ``enu`` frame Foxglove's
3D panel expects (x east, y north, z up, yaw anticlockwise from east), so the
track appears the right way round; ``/fix`` is geodetic.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from enum import IntEnum
from types import TracebackType
from typing import Any

from autonomy.control.types import ControlDecision
from autonomy.estimation.ekf import Health
from autonomy.records import CircleObstacle, Estimate
from bridge.errors import InputError
from bridge.flightlog import FlightLogWriter, WriterStats
from bridge.flightlog import schemas as s
from bridge.flightlog.schemas import JsonSchema
from bridge.records import (
    ActuatorCommand,
    ActuatorFault,
    ActuatorFrame,
    AhrsFrame,
    ContactFrame,
    DepthStateFrame,
    DvlFrame,
    GpsFrame,
    MissionMode,
    RangeFrame,
    SensorFrame,
)

__all__ = [
    "ACOUSTIC_RX",
    "ACOUSTIC_TX",
    "ACTUATORS",
    "COMMAND",
    "DECISION",
    "ESTIMATE",
    "FIX",
    "FRAME_ID",
    "GCS_COMMAND",
    "LOG",
    "MODE",
    "OBSTACLES",
    "POSE",
    "SENSOR_AHRS",
    "SENSOR_CONTACT",
    "SENSOR_DEPTH_STATE",
    "SENSOR_DVL",
    "SENSOR_GPS",
    "SENSOR_RANGE",
    "TIMING",
    "TOPICS",
    "VEHICLE_METADATA",
    "LogLevel",
    "VehicleLog",
    "acoustic_payload",
    "command_payload",
    "decision_payload",
    "estimate_payload",
    "event_payload",
    "fix_payload",
    "frame_payload",
    "frame_topic",
    "gcs_payload",
    "mode_payload",
    "obstacles_payload",
    "pose_payload",
]

ESTIMATE = "/estimate"
POSE = "/pose"
DECISION = "/decision"
COMMAND = "/command"
ACTUATORS = "/actuators"
SENSOR_DVL = "/sensor/dvl"
SENSOR_AHRS = "/sensor/ahrs"
SENSOR_GPS = "/sensor/gps"
SENSOR_RANGE = "/sensor/range"
SENSOR_DEPTH_STATE = "/sensor/depth_state"
SENSOR_CONTACT = "/sensor/contact"
TIMING = "/timing"
FIX = "/fix"
MODE = "/mode"
OBSTACLES = "/obstacles"
ACOUSTIC_TX = "/acoustic/tx"
ACOUSTIC_RX = "/acoustic/rx"
GCS_COMMAND = "/gcs/command"
LOG = "/log"

TOPICS: Mapping[str, JsonSchema] = {
    ESTIMATE: s.ESTIMATOR_STATE,
    POSE: s.FOXGLOVE_POSE_IN_FRAME,
    DECISION: s.CONTROL_DECISION,
    COMMAND: s.ACTUATOR_COMMAND,
    ACTUATORS: s.ACTUATOR_FRAME,
    SENSOR_DVL: s.DVL_FRAME,
    SENSOR_AHRS: s.AHRS_FRAME,
    SENSOR_GPS: s.GPS_FRAME,
    SENSOR_RANGE: s.RANGE_FRAME,
    SENSOR_DEPTH_STATE: s.DEPTH_STATE_FRAME,
    SENSOR_CONTACT: s.CONTACT_FRAME,
    TIMING: s.STAGE_TIMING,
    FIX: s.FOXGLOVE_LOCATION_FIX,
    MODE: s.MODE_CHANGE,
    OBSTACLES: s.FOXGLOVE_SCENE_UPDATE,
    ACOUSTIC_TX: s.ACOUSTIC_FRAME,
    ACOUSTIC_RX: s.ACOUSTIC_FRAME,
    GCS_COMMAND: s.GROUND_COMMAND,
    LOG: s.FOXGLOVE_LOG,
}
"""Every topic a vehicle's log has, with its schema (all registered when the file opens)."""

FRAME_ID = "enu"
VEHICLE_METADATA = "rasauv.vehicle"
"""The MCAP metadata record naming the vehicle (keys ``vehicle_id``, ``name``, ``fleet``)."""


class LogLevel(IntEnum):
    """foxglove.LogLevel's values."""

    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


# ------------------------------------------------------------------ payloads


def _time(t_s: float) -> dict[str, int]:
    ns = round(t_s * 1e9)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _yaw_quaternion(yaw_rad: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw_rad / 2.0), "w": math.cos(yaw_rad / 2.0)}


def _enu_pose(x_north_m: float, y_east_m: float, psi_rad: float = 0.0) -> dict[str, Any]:
    # north-east-down heading psi (clockwise from north) is ENU yaw pi/2 - psi (anticlockwise from east)
    return {
        "position": {"x": y_east_m, "y": x_north_m, "z": 0.0},
        "orientation": _yaw_quaternion(math.pi / 2.0 - psi_rad),
    }


def estimate_payload(est: Estimate, health: Health | str | None = None) -> dict[str, Any]:
    """rasauv.EstimatorState; ``health`` None when the estimate is not the EKF's (the truth, in benchmarks)."""
    return {
        "t_s": est.t_s,
        "x_m": est.x_m,
        "y_m": est.y_m,
        "psi_rad": est.psi_rad,
        "u_mps": est.u_mps,
        "v_mps": est.v_mps,
        "r_radps": est.r_radps,
        "rudder_rad": est.rudder_rad,
        "current_n_mps": est.current_ne_mps[0],
        "current_e_mps": est.current_ne_mps[1],
        "position_std_m": est.position_std_m,
        "health": None if health is None else str(health),
    }


def pose_payload(est: Estimate) -> dict[str, Any]:
    """foxglove.PoseInFrame of the estimate, in the ``enu`` frame."""
    return {"timestamp": _time(est.t_s), "frame_id": FRAME_ID, "pose": _enu_pose(est.x_m, est.y_m, est.psi_rad)}


def decision_payload(d: ControlDecision) -> dict[str, Any]:
    """rasauv.ControlDecision."""
    return {
        "t_s": d.t_s,
        "rpm": d.rpm,
        "rudder_rad": d.rudder_rad,
        "status": str(d.status),
        "relooked": d.relooked,
        "reason": str(d.reason),
        "chosen_index": d.chosen_index,
        "cost": d.cost,
        "cost_min": d.cost_min,
        "n_feasible": d.n_feasible,
        "compute_ms": d.compute_ms,
        "tube_deviation_m": d.tube_deviation_m,
        "tube_radius_m": d.tube_radius_m,
        "using_field": d.using_field,
        "speed_mps": d.speed_mps,
        "speed_clamped": d.speed_clamped,
        "relaxation": str(d.relaxation),
        "safety_m": d.safety_m,
    }


def command_payload(cmd: ActuatorCommand) -> dict[str, Any]:
    """rasauv.ActuatorCommand."""
    return {"t_s": cmd.t_s, "rpm": cmd.rpm, "rudder_rad": cmd.rudder_rad}


def _fault_names(faults: ActuatorFault) -> list[str]:
    return list(_fault_names_of(int(faults)))


@functools.lru_cache(maxsize=256)
def _fault_names_of(bits: int) -> tuple[str, ...]:
    # walking the flag's members costs more than the rest of the frame's payload; there are 8 combinations
    faults = ActuatorFault(bits)
    return tuple(f.name for f in ActuatorFault if f and f in faults and f.name is not None)


def frame_topic(frame: SensorFrame) -> str:
    """The topic a sensor frame is logged on."""
    return _FRAME_TOPICS[type(frame)]


def frame_payload(frame: SensorFrame) -> dict[str, Any]:
    """The payload of any sensor frame (its rasauv.* schema is the frame's class name)."""
    if isinstance(frame, DvlFrame):
        return {"t_s": frame.t_s, "u_ground_mps": frame.u_ground_mps, "v_ground_mps": frame.v_ground_mps}
    if isinstance(frame, AhrsFrame):
        return {"t_s": frame.t_s, "heading_rad": frame.heading_rad, "yaw_rate_radps": frame.yaw_rate_radps}
    if isinstance(frame, ActuatorFrame):
        return {
            "t_s": frame.t_s,
            "rpm": frame.rpm,
            "rudder_rad": frame.rudder_rad,
            "faults": int(frame.faults),
            "fault_names": _fault_names(frame.faults),
        }
    if isinstance(frame, GpsFrame):
        return {
            "t_s": frame.t_s,
            "lat_deg": frame.lat_deg,
            "lon_deg": frame.lon_deg,
            "horizontal_std_m": frame.horizontal_std_m,
        }
    if isinstance(frame, RangeFrame):
        return {
            "t_s": frame.t_s,
            "bearing_rel_rad": frame.bearing_rel_rad,
            "range_m": frame.range_m,
            "max_range_m": frame.max_range_m,
        }
    if isinstance(frame, ContactFrame):
        return {"t_s": frame.t_s, "other_vehicle_id": frame.other_vehicle_id, "penetration_m": frame.penetration_m}
    return {"t_s": frame.t_s, "state": str(frame.state)}


_FRAME_TOPICS: dict[type, str] = {
    DvlFrame: SENSOR_DVL,
    AhrsFrame: SENSOR_AHRS,
    GpsFrame: SENSOR_GPS,
    RangeFrame: SENSOR_RANGE,
    ActuatorFrame: ACTUATORS,
    DepthStateFrame: SENSOR_DEPTH_STATE,
    ContactFrame: SENSOR_CONTACT,
}


def fix_payload(frame: GpsFrame) -> dict[str, Any]:
    """foxglove.LocationFix of a GPS frame (diagonal covariance from its horizontal sigma)."""
    var = frame.horizontal_std_m**2
    return {
        "timestamp": _time(frame.t_s),
        "frame_id": "gps",
        "latitude": frame.lat_deg,
        "longitude": frame.lon_deg,
        "altitude": 0.0,
        "position_covariance": [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 0.0],
        "position_covariance_type": 2,  # DIAGONAL_KNOWN
    }


def mode_payload(t_s: float, mode: MissionMode, pattern: str, sequence: int = 0) -> dict[str, Any]:
    """rasauv.ModeChange."""
    return {"t_s": t_s, "mode": mode.name, "mode_value": int(mode), "pattern": pattern, "sequence": sequence}


_OBSTACLE_COLOR = {"r": 0.9, "g": 0.3, "b": 0.1, "a": 0.6}
_OBSTACLE_HEIGHT_M = 2.0


def obstacles_payload(
    t_s: float, obstacles: Sequence[CircleObstacle], confidences: Sequence[float] | None = None
) -> dict[str, Any]:
    """foxglove.SceneUpdate replacing all obstacles with these, each a cylinder of its radius.

    The metadata carries what the drawing cannot (NE centre, radius, d_s,
    confidence, the obstacle id shared by a wall's parts), so a reader gets
    the circles back without undoing the frame.
    """
    if confidences is not None and len(confidences) != len(obstacles):
        raise InputError(f"obstacles: {len(obstacles)} obstacles but {len(confidences)} confidences")
    stamp = _time(t_s)
    entities = []
    for i, o in enumerate(obstacles):
        meta = {
            "center_n_m": o.center_ne_m[0],
            "center_e_m": o.center_ne_m[1],
            "radius_m": o.radius_m,
            "safety_m": o.safety_m,
        }
        if o.obstacle_id is not None:
            meta["obstacle_id"] = o.obstacle_id
        if confidences is not None:
            meta["confidence"] = confidences[i]
        entities.append(
            {
                "timestamp": stamp,
                "frame_id": FRAME_ID,
                "id": f"obstacle-{i}",
                "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": False,
                "metadata": [{"key": k, "value": repr(float(v))} for k, v in meta.items()],
                "cylinders": [
                    {
                        "pose": _enu_pose(*o.center_ne_m),
                        "size": {"x": 2 * o.radius_m, "y": 2 * o.radius_m, "z": _OBSTACLE_HEIGHT_M},
                        "bottom_scale": 1.0,
                        "top_scale": 1.0,
                        "color": _OBSTACLE_COLOR,
                    }
                ],
            }
        )
    return {"deletions": [{"timestamp": stamp, "type": 1, "id": ""}], "entities": entities}


def obstacles_from_payload(payload: Mapping[str, Any]) -> list[CircleObstacle]:
    """The circles of an /obstacles payload (the inverse of :func:`obstacles_payload`)."""
    out = []
    for e in payload.get("entities", []):
        meta = {kv["key"]: float(kv["value"]) for kv in e.get("metadata", [])}
        if {"center_n_m", "center_e_m", "radius_m"} <= meta.keys():
            c = (meta["center_n_m"], meta["center_e_m"])
            oid = None if "obstacle_id" not in meta else int(meta["obstacle_id"])
            out.append(CircleObstacle(c, meta["radius_m"], meta.get("safety_m", 0.0), oid))
    return out


def acoustic_payload(
    t_s: float,
    direction: str,
    source_id: int,
    size_bytes: int,
    messages: Sequence[Mapping[str, Any]] = (),
    *,
    sequence: int = 0,
    accepted: bool = True,
    reject_cause: str | None = None,
) -> dict[str, Any]:
    """rasauv.AcousticFrame: ``messages`` are the frame's decoded messages (each a dict with a ``type``)."""
    if direction not in ("tx", "rx"):
        raise InputError(f"acoustic frame direction: expected 'tx' or 'rx', got {direction!r}")
    return {
        "t_s": t_s,
        "direction": direction,
        "source_id": source_id,
        "sequence": sequence,
        "size_bytes": size_bytes,
        "accepted": accepted,
        "reject_cause": reject_cause,
        "messages": [dict(m) for m in messages],
    }


def gcs_payload(
    t_s: float, source: str, command: str, parameters: Mapping[str, Any] | None = None, accepted: bool = True
) -> dict[str, Any]:
    """rasauv.GroundCommand."""
    return {
        "t_s": t_s,
        "source": source,
        "command": command,
        "parameters": dict(parameters or {}),
        "accepted": accepted,
    }


def event_payload(t_s: float, level: LogLevel | int, text: str, name: str = "rasauv") -> dict[str, Any]:
    """foxglove.Log."""
    return {"timestamp": _time(t_s), "level": int(level), "message": text, "name": name, "file": "", "line": 0}


# ------------------------------------------------------------------ the facade the vehicle loop calls


class VehicleLog:
    """One vehicle's flight log: what the vehicle loop calls each tick (a context manager).

    Each ``log_*`` turns a record into its payload and hands it to the writer,
    which is cheap inline and never blocks threaded (see :class:`bridge.flightlog.FlightLogWriter`).
    """

    def __init__(self, writer: FlightLogWriter) -> None:
        self.writer = writer

    @classmethod
    def open(
        cls,
        path: str | os.PathLike[str],
        *,
        vehicle_id: int,
        name: str = "",
        fleet: str = "",
        chunk_interval_s: float = 1.0,
        threaded: bool = False,
        queue_size: int = 20_000,
    ) -> VehicleLog:
        """Create the log file of vehicle ``vehicle_id`` at ``path`` with every topic of :data:`TOPICS`."""
        meta = {VEHICLE_METADATA: {"vehicle_id": str(vehicle_id), "name": name, "fleet": fleet}}
        return cls(
            FlightLogWriter(
                path,
                TOPICS,
                metadata=meta,
                chunk_interval_s=chunk_interval_s,
                threaded=threaded,
                queue_size=queue_size,
            )
        )

    def log_estimate(self, est: Estimate, health: Health | str | None = None) -> None:
        """The estimate on /estimate, and as a Foxglove pose on /pose."""
        self.writer.write(ESTIMATE, est.t_s, estimate_payload(est, health))
        self.writer.write(POSE, est.t_s, pose_payload(est))

    def log_decision(self, decision: ControlDecision) -> None:
        self.writer.write(DECISION, decision.t_s, decision_payload(decision))

    def log_command(self, cmd: ActuatorCommand) -> None:
        self.writer.write(COMMAND, cmd.t_s, command_payload(cmd))

    def log_frame(self, frame: SensorFrame) -> None:
        """A sensor frame on its topic (a GPS frame also as a Foxglove fix on /fix)."""
        self.writer.write(frame_topic(frame), frame.t_s, frame_payload(frame))
        if isinstance(frame, GpsFrame):
            self.writer.write(FIX, frame.t_s, fix_payload(frame))

    def log_frames(self, frames: Iterable[SensorFrame]) -> None:
        for f in frames:
            self.log_frame(f)

    def log_mode(self, t_s: float, mode: MissionMode, pattern: str, sequence: int = 0) -> None:
        """A mode or formation-pattern change (log every change, and the starting mode)."""
        self.writer.write(MODE, t_s, mode_payload(t_s, mode, pattern, sequence))

    def log_obstacles(
        self, t_s: float, obstacles: Sequence[CircleObstacle], confidences: Sequence[float] | None = None
    ) -> None:
        """The characterised obstacles as they now stand (the set replaces the previous one)."""
        self.writer.write(OBSTACLES, t_s, obstacles_payload(t_s, obstacles, confidences))

    def log_acoustic(
        self,
        t_s: float,
        direction: str,
        source_id: int,
        size_bytes: int,
        messages: Sequence[Mapping[str, Any]] = (),
        *,
        sequence: int = 0,
        accepted: bool = True,
        reject_cause: str | None = None,
    ) -> None:
        """An acoustic frame sent (``"tx"``) or received (``"rx"``), decoded."""
        payload = acoustic_payload(
            t_s,
            direction,
            source_id,
            size_bytes,
            messages,
            sequence=sequence,
            accepted=accepted,
            reject_cause=reject_cause,
        )
        self.writer.write(ACOUSTIC_TX if direction == "tx" else ACOUSTIC_RX, t_s, payload)

    def log_gcs_command(
        self, t_s: float, source: str, command: str, parameters: Mapping[str, Any] | None = None, accepted: bool = True
    ) -> None:
        self.writer.write(GCS_COMMAND, t_s, gcs_payload(t_s, source, command, parameters, accepted))

    def log_timing(self, t_s: float, stages: Mapping[str, Mapping[str, Any]], overruns: int) -> None:
        """Each stage's compute time so far (autonomy/vehicle/timing.py) and the ticks that ran late."""
        self.writer.write(
            TIMING, t_s, {"t_s": t_s, "stages": {k: dict(v) for k, v in stages.items()}, "overruns": overruns}
        )

    def log_event(self, t_s: float, level: LogLevel | int, text: str) -> None:
        """An event (INFO), a warning, or a fault (ERROR, FATAL) on /log."""
        self.writer.write(LOG, t_s, event_payload(t_s, level, text))

    def stats(self) -> WriterStats:
        return self.writer.stats()

    def close(self) -> None:
        self.writer.close()

    def kill(self) -> None:
        """Leave the file as a killed daemon leaves it (:meth:`bridge.flightlog.FlightLogWriter.kill`)."""
        self.writer.kill()

    def __enter__(self) -> VehicleLog:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.writer.__exit__(exc_type, exc, tb)
