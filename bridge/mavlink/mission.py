"""The MAVLink mission protocol on the vehicle's side: upload, download and clear, as a state machine.

Only ``MAV_MISSION_TYPE_MISSION`` is kept; a request for a fence or rally
plan is answered ``MISSION_ACK(MAV_MISSION_UNSUPPORTED)``.  Items travel as
MISSION_ITEM_INT (the vehicle requests them with MISSION_REQUEST_INT; a
ground station that answers with the deprecated float MISSION_ITEM is
accepted too, and a download request by MISSION_REQUEST is answered with
MISSION_ITEM_INT, which MAVProxy and QGroundControl both read).

What a mission is, for this vehicle:

* every ``MAV_CMD_NAV_WAYPOINT`` is a point of the path, in order;
* one ``MAV_CMD_NAV_LOITER_UNLIM``, ``NAV_LOITER_TIME`` or ``NAV_LOITER_TURNS``
  (anywhere in the sequence, at most one) is the loiter point where the
  formation gathers;
* frames ``MAV_FRAME_GLOBAL``, ``GLOBAL_RELATIVE_ALT`` and their ``_INT``
  variants; z is an *altitude* in metres, positive up, relative to the sea
  surface (home is on the surface), so the item's depth is ``-z`` and z must
  be in ``[-max_depth_m, 0]``: ArduSub's and QGroundControl's convention, and
  the one GLOBAL_POSITION_INT's ``relative_alt = -depth`` uses;
* latitude and longitude are converted to the local NED frame of the
  mission origin with pymap3d (at zero height: the path is planar).

Seq 0 is the first mission item (the spec's and PX4's convention), not a
home position as in ArduPilot's files.

Upload: MISSION_COUNT opens it (count 0 clears, count over ``max_items`` is
``MAV_MISSION_NO_SPACE``); each item is requested in turn, re-requested
after ``item_timeout_s`` up to ``retries`` times, and the upload then fails
(``MAV_MISSION_OPERATION_CANCELLED``).  An item with an unexpected seq is
``MAV_MISSION_INVALID_SEQUENCE``, except a repeat of the previous one (our
request crossed the ground station's resend), which is ignored and the
expected item re-requested.  Each item is checked on arrival and the first
bad one ends the upload with its error: ``UNSUPPORTED_FRAME``,
``UNSUPPORTED`` (command), ``INVALID_PARAM1..7`` (the field at fault),
``INVALID`` (a second loiter item, or fewer than ``min_waypoints``).
Another ground station's MISSION_COUNT during an upload is
``MAV_MISSION_DENIED``, as are uploads and clears while the vehicle says
the mission is locked (running).  Nothing replaces the stored mission
until the last item is accepted: a failed upload leaves it intact.

Download: MISSION_REQUEST_LIST answers MISSION_COUNT, and any requested
seq below the count is answered with its item, in any order (MAVProxy asks
for five at a time); the ground station's closing MISSION_ACK is counted.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, TypeAlias

import pymap3d

from bridge.mavlink.dialect import mavlink

__all__ = [
    "Mission",
    "MissionCleared",
    "MissionGeometry",
    "MissionItem",
    "MissionProtocol",
    "MissionReplaced",
    "MissionRules",
    "waypoint_mission",
]

MavMessage: TypeAlias = Any  # pymavlink is untyped

_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
# z is an altitude above the sea surface in all four (home, and AMSL 0, are the surface)
_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
_LOITERS = frozenset(
    {mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_LOITER_TURNS}
)
_PARAM_ERRORS = (
    mavlink.MAV_MISSION_INVALID_PARAM1,
    mavlink.MAV_MISSION_INVALID_PARAM2,
    mavlink.MAV_MISSION_INVALID_PARAM3,
    mavlink.MAV_MISSION_INVALID_PARAM4,
)


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it: x, y in degrees * 1e7, z altitude in m (positive up)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    @property
    def depth_m(self) -> float:
        return -self.z


@dataclass(frozen=True)
class Mission:
    """A validated mission: the path, the loiter point, and the raw items (for download).

    ``waypoints_ned_m`` are (north, east) in metres from the mission origin,
    ``depths_m`` each waypoint's depth (m, positive down); ``loiter_ned_m``
    and ``loiter_radius_m`` (param3, 0 for the vehicle's default; its sign is
    the direction as in MAVLink) are None without a loiter item.
    """

    items: tuple[MissionItem, ...]
    waypoints_ned_m: tuple[tuple[float, float], ...]
    depths_m: tuple[float, ...]
    loiter_ned_m: tuple[float, float] | None
    loiter_depth_m: float | None
    loiter_radius_m: float | None


@dataclass(frozen=True)
class MissionReplaced:
    """A complete upload was accepted; ``mission`` is the vehicle's mission from now on."""

    mission: Mission


@dataclass(frozen=True)
class MissionCleared:
    """The ground station cleared the mission (MISSION_CLEAR_ALL, or an upload of 0 items)."""


MissionEvent: TypeAlias = MissionReplaced | MissionCleared


@dataclass(frozen=True)
class MissionGeometry:
    """Geodetic (WGS-84) <-> the local NED frame of the mission origin, at the sea surface."""

    origin_lat_deg: float
    origin_lon_deg: float

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        north, east, _ = pymap3d.geodetic2ned(lat_deg, lon_deg, 0.0, self.origin_lat_deg, self.origin_lon_deg, 0.0)
        return float(north), float(east)

    def to_geodetic(self, north_m: float, east_m: float) -> tuple[float, float]:
        lat, lon, _ = pymap3d.ned2geodetic(north_m, east_m, 0.0, self.origin_lat_deg, self.origin_lon_deg, 0.0)
        return float(lat), float(lon)


@dataclass(frozen=True)
class MissionRules:
    """What the vehicle accepts: storage, depth, distance from the origin, protocol timing."""

    max_items: int = 200
    min_waypoints: int = 2
    max_depth_m: float = 100.0
    """REMUS 100's rating."""
    max_distance_m: float = 50_000.0
    """A point farther from the origin is a typo (a latitude of 0, swapped coordinates)."""
    item_timeout_s: float = 1.5
    retries: int = 5


def _finite(value: float) -> bool:
    return math.isfinite(value)


def _check_params(item: MissionItem) -> int | None:
    """The MAV_MISSION_INVALID_PARAMn for params 1-4, or None."""
    p1, p2, p3, p4 = item.param1, item.param2, item.param3, item.param4
    if item.command == _WAYPOINT:
        # hold time, acceptance radius, pass radius, yaw (NaN: the vehicle decides)
        checks = (_finite(p1) and p1 >= 0.0, _finite(p2) and p2 >= 0.0, _finite(p3), math.isnan(p4) or _finite(p4))
    elif item.command == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
        checks = (True, True, _finite(p3), math.isnan(p4) or _finite(p4))
    else:  # LOITER_TIME (param1 s) and LOITER_TURNS (param1 turns)
        checks = (_finite(p1) and p1 >= 0.0, True, _finite(p3), math.isnan(p4) or _finite(p4))
    for ok, error in zip(checks, _PARAM_ERRORS, strict=True):
        if not ok:
            return int(error)
    return None


def waypoint_mission(
    geometry: MissionGeometry, waypoints_ned_m: tuple[tuple[float, float], ...], depths_m: tuple[float, ...] = ()
) -> Mission:
    """A mission of plain waypoints (north, east m from the origin of ``geometry``), as an upload of them would be.

    What a vehicle holds before any upload (its mission file, or an upload it
    persisted before a restart), so that a ground station can download it and
    start it.  Items are ``MAV_CMD_NAV_WAYPOINT`` in
    ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT``, z = -depth (``depths_m``: one per
    waypoint, m positive down; none: at the surface).  The waypoints are the
    items' converted back, so they are within a centimetre of those given
    (the items carry degrees x 1e7).
    """
    if depths_m and len(depths_m) != len(waypoints_ned_m):
        raise ValueError(f"waypoint_mission: {len(waypoints_ned_m)} waypoints but {len(depths_m)} depths")
    depths = depths_m or (0.0,) * len(waypoints_ned_m)
    items = []
    for seq, ((north, east), depth) in enumerate(zip(waypoints_ned_m, depths, strict=True)):
        lat, lon = geometry.to_geodetic(north, east)
        frame = int(mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        x, y = round(lat * 1e7), round(lon * 1e7)
        items.append(MissionItem(seq, frame, int(_WAYPOINT), 0, 1, 0.0, 0.0, 0.0, math.nan, x, y, -float(depth)))
    return Mission(
        items=tuple(items),
        waypoints_ned_m=tuple(geometry.to_ned(i.lat_deg, i.lon_deg) for i in items),
        depths_m=tuple(float(d) for d in depths),
        loiter_ned_m=None,
        loiter_depth_m=None,
        loiter_radius_m=None,
    )


class MissionProtocol:
    """The vehicle's mission store and the protocol that changes it; one transaction at a time.

    ``handle`` takes one decoded MISSION_* message from ``(src_system,
    src_component)`` and returns the messages to send; ``tick`` the
    re-requests and the timeout's failure.  Accepted changes are collected in
    :meth:`take_events`.  ``locked()`` (a callback of the vehicle) refuses
    uploads and clears while it is true.
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        geometry: MissionGeometry,
        rules: MissionRules | None = None,
        locked: Callable[[], bool] = lambda: False,
        counters: Counter[str] | None = None,
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.geometry = geometry
        self.rules = rules or MissionRules()
        self.locked = locked
        self.mission: Mission | None = None
        self.counters: Counter[str] = counters if counters is not None else Counter()
        self._events: list[MissionEvent] = []
        # the upload in progress
        self._partner: tuple[int, int] | None = None
        self._count = 0
        self._received: list[MissionItem] = []
        self._deadline_s = 0.0
        self._retries_left = 0

    @property
    def uploading(self) -> bool:
        return self._partner is not None

    def take_events(self) -> list[MissionEvent]:
        events, self._events = self._events, []
        return events

    # -- messages out --------------------------------------------------------------------

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int = _MISSION) -> MavMessage:
        name = (
            mavlink.enums["MAV_MISSION_RESULT"][result].name
            if result in mavlink.enums["MAV_MISSION_RESULT"]
            else str(result)
        )
        self.counters[f"mission.ack.{name}"] += 1
        return mavlink.MAVLink_mission_ack_message(partner[0], partner[1], result, mission_type)

    def _request(self, seq: int) -> MavMessage:
        assert self._partner is not None
        return mavlink.MAVLink_mission_request_int_message(self._partner[0], self._partner[1], seq, _MISSION)

    def item_message(self, item: MissionItem, partner: tuple[int, int]) -> MavMessage:
        return mavlink.MAVLink_mission_item_int_message(
            partner[0], partner[1], item.seq, item.frame, item.command, item.current, item.autocontinue,
            item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, _MISSION,
        )  # fmt: skip

    # -- messages in ---------------------------------------------------------------------

    def handle(self, msg: MavMessage, src: tuple[int, int], now_s: float) -> list[MavMessage]:
        kind = msg.get_type()
        mission_type = int(getattr(msg, "mission_type", _MISSION))
        if kind == "MISSION_ACK":
            return []  # the end of a download, or a ground station's own refusal: nothing to do
        if mission_type != _MISSION:
            self.counters["mission.refused_type"] += 1
            return [self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)]
        if kind == "MISSION_COUNT":
            return self._on_count(int(msg.count), src, now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, kind, src, now_s)
        if kind == "MISSION_REQUEST_LIST":
            count = len(self.mission.items) if self.mission is not None else 0
            return [mavlink.MAVLink_mission_count_message(src[0], src[1], count, _MISSION)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(int(msg.seq), src)
        if kind == "MISSION_CLEAR_ALL":
            return self._on_clear(src)
        return []

    def tick(self, now_s: float) -> list[MavMessage]:
        """Re-request the expected item after a timeout; give up after the retries."""
        if self._partner is None or now_s < self._deadline_s:
            return []
        if self._retries_left <= 0:
            partner = self._partner
            self._abort()
            self.counters["mission.upload.timeout"] += 1
            return [self._ack(partner, mavlink.MAV_MISSION_OPERATION_CANCELLED)]
        self._retries_left -= 1
        self._deadline_s = now_s + self.rules.item_timeout_s
        self.counters["mission.upload.rerequest"] += 1
        return [self._request(len(self._received))]

    def _on_count(self, count: int, src: tuple[int, int], now_s: float) -> list[MavMessage]:
        if self._partner is not None and self._partner != src:
            return [self._ack(src, mavlink.MAV_MISSION_DENIED)]
        if self.locked():
            return [self._ack(src, mavlink.MAV_MISSION_DENIED)]
        if count > self.rules.max_items:
            self._abort()
            return [self._ack(src, mavlink.MAV_MISSION_NO_SPACE)]
        if count == 0:
            self._abort()
            self._clear()
            return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED)]
        # a new MISSION_COUNT from the same partner restarts its upload (the spec's retry of the count)
        self._partner, self._count, self._received = src, count, []
        self._deadline_s = now_s + self.rules.item_timeout_s
        self._retries_left = self.rules.retries
        return [self._request(0)]

    def _on_item(self, msg: MavMessage, kind: str, src: tuple[int, int], now_s: float) -> list[MavMessage]:
        if self._partner is None:
            self.counters["drop.item_without_upload"] += 1
            return []
        if src != self._partner:
            return [self._ack(src, mavlink.MAV_MISSION_DENIED)]
        expected = len(self._received)
        seq = int(msg.seq)
        if seq == expected - 1:
            self.counters["mission.upload.duplicate"] += 1
            return [self._request(expected)]
        if seq != expected:
            return self._fail(mavlink.MAV_MISSION_INVALID_SEQUENCE)
        item, error = self._item_from(msg, kind)
        if error is not None:
            return self._fail(error)
        assert item is not None
        self._received.append(item)
        if len(self._received) < self._count:
            self._deadline_s = now_s + self.rules.item_timeout_s
            self._retries_left = self.rules.retries
            return [self._request(len(self._received))]
        return self._complete()

    def _item_from(self, msg: MavMessage, kind: str) -> tuple[MissionItem | None, int | None]:
        frame = int(msg.frame)
        if frame not in _FRAMES:
            return None, int(mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
        if kind == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        else:  # the deprecated float item: degrees
            if not _finite(msg.x):
                return None, int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
            if not _finite(msg.y):
                return None, int(mavlink.MAV_MISSION_INVALID_PARAM6_Y)
            x, y = round(float(msg.x) * 1e7), round(float(msg.y) * 1e7)
        item = MissionItem(
            int(msg.seq), frame, int(msg.command), int(msg.current), int(msg.autocontinue),
            float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4), x, y, float(msg.z),
        )  # fmt: skip
        return item, self._check_item(item)

    def _check_item(self, item: MissionItem) -> int | None:
        if item.command != _WAYPOINT and item.command not in _LOITERS:
            return int(mavlink.MAV_MISSION_UNSUPPORTED)
        error = _check_params(item)
        if error is not None:
            return error
        if not -900_000_000 <= item.x <= 900_000_000:
            return int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return int(mavlink.MAV_MISSION_INVALID_PARAM6_Y)
        north, east = self.geometry.to_ned(item.lat_deg, item.lon_deg)
        if math.hypot(north, east) > self.rules.max_distance_m:
            return int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
        if not (_finite(item.z) and -self.rules.max_depth_m <= item.z <= 0.0):
            return int(mavlink.MAV_MISSION_INVALID_PARAM7)
        if item.command in _LOITERS and any(i.command in _LOITERS for i in self._received):
            return int(mavlink.MAV_MISSION_INVALID)  # one loiter point
        return None

    def _complete(self) -> list[MavMessage]:
        partner = self._partner
        assert partner is not None
        items = tuple(self._received)
        self._abort()
        if sum(1 for i in items if i.command == _WAYPOINT) < self.rules.min_waypoints:
            return [self._ack(partner, mavlink.MAV_MISSION_INVALID)]
        self.mission = self._build(items)
        self._events.append(MissionReplaced(self.mission))
        return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED)]

    def _build(self, items: tuple[MissionItem, ...]) -> Mission:
        waypoints = [i for i in items if i.command == _WAYPOINT]
        loiter = next((i for i in items if i.command in _LOITERS), None)
        return Mission(
            items=tuple(replace(i, current=0) for i in items),
            waypoints_ned_m=tuple(self.geometry.to_ned(i.lat_deg, i.lon_deg) for i in waypoints),
            depths_m=tuple(i.depth_m for i in waypoints),
            loiter_ned_m=self.geometry.to_ned(loiter.lat_deg, loiter.lon_deg) if loiter is not None else None,
            loiter_depth_m=loiter.depth_m if loiter is not None else None,
            loiter_radius_m=loiter.param3 if loiter is not None else None,
        )

    def _fail(self, result: int) -> list[MavMessage]:
        partner = self._partner
        assert partner is not None
        self._abort()
        self.counters["mission.upload.failed"] += 1
        return [self._ack(partner, result)]

    def _abort(self) -> None:
        self._partner, self._count, self._received = None, 0, []

    def _on_request(self, seq: int, src: tuple[int, int]) -> list[MavMessage]:
        if self._partner is not None and self._partner == src:
            # the ground station asks while uploading: it gave up on its upload
            self._abort()
        if self.mission is None or not 0 <= seq < len(self.mission.items):
            return [self._ack(src, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        return [self.item_message(self.mission.items[seq], src)]

    def _on_clear(self, src: tuple[int, int]) -> list[MavMessage]:
        if self.locked() or (self._partner is not None and self._partner != src):
            return [self._ack(src, mavlink.MAV_MISSION_DENIED)]
        self._abort()
        self._clear()
        return [self._ack(src, mavlink.MAV_MISSION_ACCEPTED)]

    def _clear(self) -> None:
        had = self.mission is not None
        self.mission = None
        if had:
            self._events.append(MissionCleared())
