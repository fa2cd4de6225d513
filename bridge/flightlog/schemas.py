"""The JSON schemas of the flight log's topics.

Where Foxglove has a well-known schema for the thing (a pose, a geodetic fix,
3D scene entities, a log line), the log uses its name and shape, so Foxglove
draws the vehicle, its fixes and the obstacles without any configuration;
Foxglove recognises a schema by its *name* (``foxglove.PoseInFrame``), so
these are never renamed.  Everything else is ours, under ``rasauv.``: flat
objects of SI numbers whose field names carry their units, like the records
they come from.  The schemas describe what the payload dicts hold; JSON Schema
allows extra fields, and readers ignore the ones they do not know.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "ACOUSTIC_FRAME",
    "ACTUATOR_COMMAND",
    "ACTUATOR_FRAME",
    "AHRS_FRAME",
    "ALL_SCHEMAS",
    "CONTACT_FRAME",
    "CONTROL_DECISION",
    "DEPTH_STATE_FRAME",
    "DVL_FRAME",
    "ESTIMATOR_STATE",
    "FOXGLOVE_LOCATION_FIX",
    "FOXGLOVE_LOG",
    "FOXGLOVE_POSE_IN_FRAME",
    "FOXGLOVE_SCENE_UPDATE",
    "GPS_FRAME",
    "GROUND_COMMAND",
    "MODE_CHANGE",
    "RANGE_FRAME",
    "STAGE_TIMING",
    "TRUTH_STATE",
    "JsonSchema",
]


@dataclass(frozen=True)
class JsonSchema:
    """A named JSON schema as an MCAP schema record carries it (encoding ``jsonschema``)."""

    name: str
    schema: Mapping[str, Any] = field(repr=False)

    def encoded(self) -> bytes:
        return json.dumps({"title": self.name, **self.schema}, separators=(",", ":")).encode()


# ----------------------------------------------------------------- building blocks

_NUMBER: dict[str, Any] = {"type": "number"}
_INTEGER: dict[str, Any] = {"type": "integer"}
_STRING: dict[str, Any] = {"type": "string"}
_BOOLEAN: dict[str, Any] = {"type": "boolean"}
_NULLABLE_NUMBER: dict[str, Any] = {"type": ["number", "null"]}  # NaN and inf are written as null (JSON has neither)


def _object(title: str | None = None, /, **properties: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object", "properties": dict(properties)}
    if title is not None:
        out["title"] = title
    return out


def _array(items: Mapping[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": dict(items)}


def _enum(title: str, values: Mapping[str, int]) -> dict[str, Any]:
    return {"title": title, "oneOf": [{"title": k, "const": v} for k, v in values.items()]}


_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_DURATION = {
    "type": "object",
    "title": "duration",
    "properties": {"sec": _INTEGER, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
}
_VECTOR3 = _object("foxglove.Vector3", x=_NUMBER, y=_NUMBER, z=_NUMBER)
_QUATERNION = _object("foxglove.Quaternion", x=_NUMBER, y=_NUMBER, z=_NUMBER, w=_NUMBER)
_POSE = _object("foxglove.Pose", position=_VECTOR3, orientation=_QUATERNION)
_COLOR = _object("foxglove.Color", r=_NUMBER, g=_NUMBER, b=_NUMBER, a=_NUMBER)
_KEY_VALUE = _object("foxglove.KeyValuePair", key=_STRING, value=_STRING)
_CYLINDER = _object(
    "foxglove.CylinderPrimitive", pose=_POSE, size=_VECTOR3, bottom_scale=_NUMBER, top_scale=_NUMBER, color=_COLOR
)
_SPHERE = _object("foxglove.SpherePrimitive", pose=_POSE, size=_VECTOR3, color=_COLOR)
_TEXT = _object(
    "foxglove.TextPrimitive",
    pose=_POSE,
    billboard=_BOOLEAN,
    font_size=_NUMBER,
    scale_invariant=_BOOLEAN,
    color=_COLOR,
    text=_STRING,
)
_SCENE_ENTITY = _object(
    "foxglove.SceneEntity",
    timestamp=_TIME,
    frame_id=_STRING,
    id=_STRING,
    lifetime=_DURATION,
    frame_locked=_BOOLEAN,
    metadata=_array(_KEY_VALUE),
    cylinders=_array(_CYLINDER),
    spheres=_array(_SPHERE),
    texts=_array(_TEXT),
)
_SCENE_DELETION = _object(
    "foxglove.SceneEntityDeletion",
    timestamp=_TIME,
    type=_enum("foxglove.SceneEntityDeletionType", {"MATCHING_ID": 0, "ALL": 1}),
    id=_STRING,
)

# ----------------------------------------------------------------- Foxglove's well-known schemas

FOXGLOVE_POSE_IN_FRAME = JsonSchema(
    "foxglove.PoseInFrame",
    {
        "description": "A timestamped pose for an object or reference frame in 3D space",
        **_object(timestamp=_TIME, frame_id=_STRING, pose=_POSE),
    },
)
FOXGLOVE_LOCATION_FIX = JsonSchema(
    "foxglove.LocationFix",
    {
        "description": "A navigation satellite fix for any Global Navigation Satellite System",
        **_object(
            timestamp=_TIME,
            frame_id=_STRING,
            latitude=_NUMBER,
            longitude=_NUMBER,
            altitude=_NUMBER,
            position_covariance={"type": "array", "items": _NUMBER, "minItems": 9, "maxItems": 9},
            position_covariance_type=_enum(
                "foxglove.PositionCovarianceType", {"UNKNOWN": 0, "APPROXIMATED": 1, "DIAGONAL_KNOWN": 2, "KNOWN": 3}
            ),
        ),
    },
)
FOXGLOVE_SCENE_UPDATE = JsonSchema(
    "foxglove.SceneUpdate",
    {
        "description": "An update to the entities displayed in a 3D scene",
        **_object(deletions=_array(_SCENE_DELETION), entities=_array(_SCENE_ENTITY)),
    },
)
FOXGLOVE_LOG = JsonSchema(
    "foxglove.Log",
    {
        "description": "A log message",
        **_object(
            timestamp=_TIME,
            level=_enum(
                "foxglove.LogLevel", {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
            ),
            message=_STRING,
            name=_STRING,
            file=_STRING,
            line={"type": "integer", "minimum": 0},
        ),
    },
)

# ----------------------------------------------------------------- ours


def _ours(name: str, description: str, **properties: Mapping[str, Any]) -> JsonSchema:
    # every record of ours has its measurement time on the vehicle's clock
    return JsonSchema(f"rasauv.{name}", {"description": description, **_object(t_s=_NUMBER, **properties)})


ESTIMATOR_STATE = _ours(
    "EstimatorState",
    "The navigation estimate the controller acts on (north-east frame, water-relative velocities) and the EKF's health",
    x_m=_NUMBER,
    y_m=_NUMBER,
    psi_rad=_NUMBER,
    u_mps=_NUMBER,
    v_mps=_NUMBER,
    r_radps=_NUMBER,
    rudder_rad=_NUMBER,
    current_n_mps=_NUMBER,
    current_e_mps=_NUMBER,
    position_std_m=_NULLABLE_NUMBER,
    health={"type": ["string", "null"], "description": "ok, degraded, failed, uninitialised; null: truth, no EKF"},
)
CONTROL_DECISION = _ours(
    "ControlDecision",
    "One controller step: the command chosen, J*, the feasible count, whether it re-ran the lookup, its compute time",
    rpm=_NUMBER,
    rudder_rad=_NUMBER,
    status=_STRING,
    relooked=_BOOLEAN,
    reason=_STRING,
    chosen_index=_INTEGER,
    cost=_NULLABLE_NUMBER,
    cost_min=_NULLABLE_NUMBER,
    n_feasible=_INTEGER,
    compute_ms=_NUMBER,
    tube_deviation_m=_NUMBER,
    tube_radius_m=_NUMBER,
    using_field=_BOOLEAN,
    speed_mps=_NULLABLE_NUMBER,
    speed_clamped=_BOOLEAN,
    relaxation=_STRING,  # how far the lookup gave way: none, cohesion, speed, safety_margin, safe_stop
    safety_m=_NULLABLE_NUMBER,  # the d_s the choice kept (null: no obstacle near)
)
ACTUATOR_COMMAND = _ours("ActuatorCommand", "What the autonomy asked of the actuators", rpm=_NUMBER, rudder_rad=_NUMBER)
ACTUATOR_FRAME = _ours(
    "ActuatorFrame",
    "The actuators' actual state and the board's fault bits",
    rpm=_NUMBER,
    rudder_rad=_NUMBER,
    faults=_INTEGER,
    fault_names=_array(_STRING),
)
DVL_FRAME = _ours("DvlFrame", "DVL bottom-track velocity, body frame", u_ground_mps=_NUMBER, v_ground_mps=_NUMBER)
AHRS_FRAME = _ours("AhrsFrame", "AHRS heading and yaw rate", heading_rad=_NUMBER, yaw_rate_radps=_NUMBER)
GPS_FRAME = _ours("GpsFrame", "A GPS fix (surfaced only)", lat_deg=_NUMBER, lon_deg=_NUMBER, horizontal_std_m=_NUMBER)
RANGE_FRAME = _ours(
    "RangeFrame",
    "One range-finder return (range null: nothing within max range)",
    bearing_rel_rad=_NUMBER,
    range_m=_NULLABLE_NUMBER,
    max_range_m=_NUMBER,
)
DEPTH_STATE_FRAME = _ours(
    "DepthStateFrame", "The board's depth state: on every change, and once a second", state=_STRING
)
CONTACT_FRAME = _ours(
    "ContactFrame",
    "The board's report that the hull touched something, once when it began (other_vehicle_id null: an obstacle)",
    other_vehicle_id={"type": ["integer", "null"]},
    penetration_m=_NUMBER,
)
_STAGE = _object(
    ticks=_INTEGER, mean_ms=_NULLABLE_NUMBER, p99_ms=_NULLABLE_NUMBER, max_ms=_NULLABLE_NUMBER, overruns=_INTEGER
)
STAGE_TIMING = _ours(
    "StageTiming",
    "Compute time per stage of the vehicle's tick so far, and the overruns each stage caused",
    stages={"type": "object", "additionalProperties": _STAGE},
    overruns=_INTEGER,
)
TRUTH_STATE = _ours(
    "TruthState",
    "The emulated vehicle's true state (the emulation layer's, for scoring; no vehicle reads it)",
    utc_s=_NUMBER,
    north_m=_NUMBER,
    east_m=_NUMBER,
    heading_rad=_NUMBER,
    depth_m=_NUMBER,
    depth_state=_STRING,
)
MODE_CHANGE = _ours(
    "ModeChange",
    "The mission mode or the formation pattern changed",
    mode=_STRING,
    mode_value=_INTEGER,
    pattern=_STRING,
    sequence=_INTEGER,
)
ACOUSTIC_FRAME = _ours(
    "AcousticFrame",
    "An acoustic frame sent or received, with its size and the messages it carried, decoded",
    direction={"type": "string", "enum": ["tx", "rx"]},
    source_id=_INTEGER,
    sequence=_INTEGER,
    size_bytes=_INTEGER,
    accepted=_BOOLEAN,
    reject_cause={"type": ["string", "null"]},
    messages=_array({"type": "object"}),
)
GROUND_COMMAND = _ours(
    "GroundCommand",
    "A command received from the ground station",
    source=_STRING,
    command=_STRING,
    parameters={"type": "object"},
    accepted=_BOOLEAN,
)

ALL_SCHEMAS: tuple[JsonSchema, ...] = (
    FOXGLOVE_POSE_IN_FRAME,
    FOXGLOVE_LOCATION_FIX,
    FOXGLOVE_SCENE_UPDATE,
    FOXGLOVE_LOG,
    ESTIMATOR_STATE,
    CONTROL_DECISION,
    ACTUATOR_COMMAND,
    ACTUATOR_FRAME,
    DVL_FRAME,
    AHRS_FRAME,
    GPS_FRAME,
    RANGE_FRAME,
    DEPTH_STATE_FRAME,
    CONTACT_FRAME,
    TRUTH_STATE,
    STAGE_TIMING,
    MODE_CHANGE,
    ACOUSTIC_FRAME,
    GROUND_COMMAND,
)
