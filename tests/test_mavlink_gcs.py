"""The ground-station link: a pymavlink codec plays the ground station, in memory and over loopback UDP."""

from __future__ import annotations

import math
import select
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from bridge.mavlink.dialect import AUTONOMY_COMPONENT_ID, GCS_COMPONENT_ID, mavlink, new_codec
from bridge.mavlink.gcs import (
    AbortRequested,
    ArmChanged,
    GcsLinkConfig,
    GroundStationLink,
    MissionStartRequested,
    ModeRequested,
    ResumeRequested,
    TelemetryRates,
    VehicleStatus,
)
from bridge.mavlink.mission import MissionGeometry, waypoint_mission
from bridge.mavlink.params import ParameterStore, ParamKind, ParamSpec
from bridge.records import MissionMode
from bridge.transport import DatagramTransport, UdpAddress, UdpTransport, memory_pair

VID = 3
LAT0, LON0 = 41.1850, -8.7060
WALL = 1.8e9  # 2027, UTC seconds


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Gcs:
    """A ground station: a pymavlink codec on the other end of the transport.

    Over UDP, ``vehicle_fd`` is the vehicle's socket: a send waits until the
    datagram is there to read, and a receive until the vehicle's datagrams
    stop arriving, so the tests read the same over UDP as in memory.
    """

    def __init__(self, transport: DatagramTransport, sysid: int = 255, vehicle_fd: int | None = None) -> None:
        self.transport = transport
        self.codec = new_codec(sysid, GCS_COMPONENT_ID)
        self.inbox: list[Any] = []
        self.vehicle_fd = vehicle_fd

    def send(self, msg: Any) -> None:
        self.transport.send(msg.pack(self.codec))
        self.codec.seq = (self.codec.seq + 1) % 256
        if self.vehicle_fd is not None:
            select.select([self.vehicle_fd], [], [], 1.0)

    def _arrived(self) -> list[bytes]:
        if self.vehicle_fd is None:
            return self.transport.receive()
        assert isinstance(self.transport, UdpTransport)
        datagrams: list[bytes] = []
        while select.select([self.transport.fileno()], [], [], 0.005)[0]:
            datagrams.extend(self.transport.receive())
        return datagrams

    def receive(self) -> list[Any]:
        for datagram in self._arrived():
            for m in self.codec.parse_buffer(datagram) or []:
                if m.get_type() != "BAD_DATA":
                    self.inbox.append(m)
        out, self.inbox = self.inbox, []
        return out

    def command(self, command: int, *params: float, confirmation: int = 0, target: int = VID) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.send(mavlink.MAVLink_command_long_message(target, AUTONOMY_COMPONENT_ID, command, confirmation, *p))


def status(**kw: Any) -> VehicleStatus:
    base: dict[str, Any] = {"t_s": 12.5, "mode": MissionMode.IDLE, "armed": False}
    base.update(kw)
    return VehicleStatus(**base)


def small_store() -> ParameterStore:
    return ParameterStore([ParamSpec("FORM_DS_M", ParamKind.FLOAT, 4.0, 0.0, 50.0, "d_s", "m")])


def make_link(
    transport: DatagramTransport, clock: Clock, key: bytes | None = None, rates: TelemetryRates | None = None
) -> GroundStationLink:
    return GroundStationLink(
        transport, VID, LAT0, LON0, small_store(), clock, lambda: WALL, signing_key=key, rates=rates
    )


@pytest.fixture(params=["memory", "udp"])
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[GroundStationLink, Gcs, Clock]]:
    """Every ground-station test runs twice: in memory, and over real UDP on loopback."""
    clock = Clock()
    if request.param == "memory":
        vehicle_end, gcs_end = memory_pair()
        yield make_link(vehicle_end, clock), Gcs(gcs_end), clock
        return
    # The vehicle sends to a configured peer ([gcs] peer): telemetry flows before the ground station speaks.
    with (
        UdpTransport(bind=UdpAddress("127.0.0.1", 0)) as gcs_udp,
        UdpTransport(bind=UdpAddress("127.0.0.1", 0), peer=gcs_udp.local_address) as vehicle_udp,
    ):
        vehicle_udp.send(b"")  # the ground station learns the vehicle's address, as from its first telemetry
        select.select([gcs_udp.fileno()], [], [], 1.0)
        gcs_udp.receive()
        yield make_link(vehicle_udp, clock), Gcs(gcs_udp, vehicle_fd=vehicle_udp.fileno()), clock


def of(messages: list[Any], kind: str) -> list[Any]:
    return [m for m in messages if m.get_type() == kind]


def acks(messages: list[Any]) -> list[tuple[int, int]]:
    return [(m.command, m.result) for m in of(messages, "COMMAND_ACK")]


def run(link: GroundStationLink, clock: Clock, seconds: float, dt: float = 0.05, **kw: Any) -> list[Any]:
    events: list[Any] = []
    for _ in range(round(seconds / dt)):
        events.extend(link.update(status(**kw)))
        clock.t += dt
    return events


# -- telemetry -----------------------------------------------------------------------------


def test_heartbeat_is_a_submarine_with_our_mode_in_custom_mode(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(mode=MissionMode.B, armed=True, system_status=mavlink.MAV_STATE_ACTIVE))
    (hb,) = of(gcs.receive(), "HEARTBEAT")
    assert hb.get_srcSystem() == VID and hb.get_srcComponent() == AUTONOMY_COMPONENT_ID
    assert hb.type == mavlink.MAV_TYPE_SUBMARINE and hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == MissionMode.B.value and hb.system_status == mavlink.MAV_STATE_ACTIVE
    assert hb.get_header().mlen and hb._header.incompat_flags == 0  # MAVLink 2, unsigned


def test_heartbeat_disarmed_has_no_armed_flag(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(armed=False))
    (hb,) = of(gcs.receive(), "HEARTBEAT")
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_heartbeat_is_sent_at_one_hertz(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, clock = pair
    run(link, clock, 10.0)
    assert len(of(gcs.receive(), "HEARTBEAT")) == 10


def test_default_rates_over_ten_seconds(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, clock = pair
    run(link, clock, 10.0)
    got = gcs.receive()
    assert len(of(got, "ATTITUDE")) == 40
    assert len(of(got, "GLOBAL_POSITION_INT")) == 20
    assert len(of(got, "SYS_STATUS")) == 10
    assert len(of(got, "HOME_POSITION")) == 2


def test_global_position_int_matches_pymap3d(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(x_m=250.0, y_m=-120.0, depth_m=7.5, psi_rad=-math.pi / 2, vn_mps=1.2, ve_mps=-0.4))
    (m,) = of(gcs.receive(), "GLOBAL_POSITION_INT")
    lat, lon, _ = pymap3d.ned2geodetic(250.0, -120.0, 0.0, LAT0, LON0, 0.0)
    assert m.lat == round(lat * 1e7) and m.lon == round(lon * 1e7)
    assert m.relative_alt == -7500 and m.alt == -7500
    assert (m.vx, m.vy, m.vz) == (120, -40, 0)
    assert m.hdg == 27000
    assert m.time_boot_ms == 12500


def test_local_position_ned_has_depth_as_z(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(x_m=3.0, y_m=-4.0, depth_m=2.0, vn_mps=0.5, ve_mps=0.25))
    (m,) = of(gcs.receive(), "LOCAL_POSITION_NED")
    assert (m.x, m.y, m.z, m.vx, m.vy, m.vz) == (3.0, -4.0, 2.0, 0.5, 0.25, 0.0)


def test_attitude_carries_heading_wrapped_and_yaw_rate(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(psi_rad=1.5 * math.pi, yaw_rate_radps=0.1))
    (m,) = of(gcs.receive(), "ATTITUDE")
    assert m.yaw == pytest.approx(-0.5 * math.pi, abs=1e-6) and m.yawspeed == pytest.approx(0.1)
    assert (m.roll, m.pitch) == (0.0, 0.0)


def test_sys_status_reports_an_unhealthy_estimator_and_battery(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(estimator_healthy=False, battery_fraction=0.42))
    (m,) = of(gcs.receive(), "SYS_STATUS")
    assert m.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_AHRS
    assert not m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_AHRS
    assert m.battery_remaining == 42


def test_home_position_is_the_home_in_geodetic_and_local(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(home_ned_m=(10.0, 20.0)))
    (m,) = of(gcs.receive(), "HOME_POSITION")
    lat, lon, _ = pymap3d.ned2geodetic(10.0, 20.0, 0.0, LAT0, LON0, 0.0)
    assert (m.latitude, m.longitude) == (round(lat * 1e7), round(lon * 1e7))
    assert (m.x, m.y, m.z) == (10.0, 20.0, 0.0)


def test_mission_current_without_a_mission(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(mission_seq=0))
    (m,) = of(gcs.receive(), "MISSION_CURRENT")
    assert (m.seq, m.total, m.mission_state) == (0, 0, mavlink.MISSION_STATE_NO_MISSION)


def test_named_value_float_carries_the_figures(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(figures=(("FORM_ERR", 1.25), ("J_STAR", 30.5), ("EKF_SIG", 2.0), ("TOO_LONG_NAME", 1.0))))
    got = {m.name: m.value for m in of(gcs.receive(), "NAMED_VALUE_FLOAT")}
    assert got == {"FORM_ERR": 1.25, "J_STAR": 30.5, "EKF_SIG": 2.0}
    assert link.counters["drop.figure_name_too_long"] == 1


def test_mode_change_is_announced_in_statustext(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.update(status(mode=MissionMode.LOITER))
    gcs.receive()
    link.update(status(mode=MissionMode.A))
    (text,) = of(gcs.receive(), "STATUSTEXT")
    assert text.text == "mode LOITER -> A" and text.severity == mavlink.MAV_SEVERITY_INFO


def test_say_splits_a_long_text_in_chunks(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    link.say(mavlink.MAV_SEVERITY_WARNING, "obstacle " + "x" * 80)
    chunks = of(gcs.receive(), "STATUSTEXT")
    assert [c.chunk_seq for c in chunks] == [0, 1] and len({c.id for c in chunks}) == 1 and chunks[0].id != 0
    assert "".join(c.text for c in chunks) == "obstacle " + "x" * 80


# -- message rates -------------------------------------------------------------------------


def test_set_message_interval_changes_the_rate(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, clock = pair
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 100_000)
    run(link, clock, 5.0)
    got = gcs.receive()
    assert acks(got) == [(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_ACCEPTED)]
    assert len(of(got, "ATTITUDE")) == 50


def test_set_message_interval_minus_one_stops_and_zero_restores(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, clock = pair
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1)
    run(link, clock, 3.0)
    assert not of(gcs.receive(), "GLOBAL_POSITION_INT")
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0)
    run(link, clock, 3.0)
    assert len(of(gcs.receive(), "GLOBAL_POSITION_INT")) == 6


@pytest.mark.parametrize(
    ("msg_id", "interval_us"),
    [(mavlink.MAVLINK_MSG_ID_HEARTBEAT, 100_000), (mavlink.MAVLINK_MSG_ID_ATTITUDE, 1000), (9999, 100_000)],
    ids=["heartbeat-fixed", "too-fast", "not-streamed"],
)
def test_set_message_interval_denied(pair: tuple[GroundStationLink, Gcs, Clock], msg_id: int, interval_us: int) -> None:
    link, gcs, _ = pair
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
    link.update(status())
    assert acks(gcs.receive()) == [(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_DENIED)]


def test_get_message_interval_answers_message_interval(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    gcs.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE)
    link.update(status())
    got = gcs.receive()
    assert acks(got) == [(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_ACCEPTED)]
    (m,) = of(got, "MESSAGE_INTERVAL")
    assert (m.message_id, m.interval_us) == (mavlink.MAVLINK_MSG_ID_ATTITUDE, 250_000)


@pytest.mark.parametrize(
    ("msg_id", "kind"),
    [
        (mavlink.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION"),
        (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION"),
        (mavlink.MAVLINK_MSG_ID_HEARTBEAT, "HEARTBEAT"),
    ],
)
def test_request_message_is_answered(pair: tuple[GroundStationLink, Gcs, Clock], msg_id: int, kind: str) -> None:
    link, gcs, clock = pair
    link.update(status())
    gcs.receive()
    clock.t += 0.01
    gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id)
    link.update(status())
    got = gcs.receive()
    assert acks(got) == [(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_RESULT_ACCEPTED)]
    assert len(of(got, kind)) == 1


def test_autopilot_version_advertises_c_cast_params_and_mission_int(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    gcs.command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    link.update(status())
    (m,) = of(gcs.receive(), "AUTOPILOT_VERSION")
    assert m.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert m.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT


def test_request_message_for_an_unknown_message_is_denied(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 9999)
    link.update(status())
    assert acks(gcs.receive()) == [(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_RESULT_DENIED)]


# -- commands ------------------------------------------------------------------------------


def command_result(
    pair: tuple[GroundStationLink, Gcs, Clock], command: int, *params: float, **kw: Any
) -> tuple[int, list[Any]]:
    link, gcs, _ = pair
    gcs.command(command, *params)
    events = link.update(status(**kw))
    got = acks(gcs.receive())
    assert len(got) == 1 and got[0][0] == command
    return got[0][1], events


def test_arm_is_accepted_and_reported(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    assert command_result(pair, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [ArmChanged(True)],
    )


def test_arm_when_armed_is_accepted_without_event(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    assert command_result(pair, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, armed=True) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [],
    )


def test_arm_in_emergency_is_temporarily_rejected(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    result, events = command_result(
        pair, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, system_status=mavlink.MAV_STATE_EMERGENCY
    )
    assert (result, events) == (mavlink.MAV_RESULT_TEMPORARILY_REJECTED, [])


def test_disarm_during_a_mission_needs_force(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    kw = {"armed": True, "mode": MissionMode.A}
    assert command_result(pair, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, **kw) == (
        mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
        [],
    )
    assert command_result(pair, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196, **kw) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [ArmChanged(False)],
    )


def test_mission_start_without_a_mission_is_denied(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    assert command_result(pair, mavlink.MAV_CMD_MISSION_START, armed=True) == (mavlink.MAV_RESULT_DENIED, [])


def upload_minimal_mission(link: GroundStationLink, gcs: Gcs) -> None:
    points = [(0.0, 0.0), (100.0, 0.0)]
    gcs.send(mavlink.MAVLink_mission_count_message(VID, AUTONOMY_COMPONENT_ID, len(points), 0))
    link.update(status())
    for seq, (n, e) in enumerate(points):
        lat, lon, _ = pymap3d.ned2geodetic(n, e, 0.0, LAT0, LON0, 0.0)
        gcs.send(
            mavlink.MAVLink_mission_item_int_message(
                VID, AUTONOMY_COMPONENT_ID, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, math.nan, round(lat * 1e7), round(lon * 1e7), -2.0, 0,
            )
        )  # fmt: skip
        link.update(status())
    assert link.mission is not None
    gcs.receive()


def test_mission_start_disarmed_is_temporarily_rejected(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    upload_minimal_mission(pair[0], pair[1])
    assert command_result(pair, mavlink.MAV_CMD_MISSION_START) == (mavlink.MAV_RESULT_TEMPORARILY_REJECTED, [])


def test_mission_start_armed_with_a_mission_is_accepted(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    upload_minimal_mission(pair[0], pair[1])
    assert command_result(pair, mavlink.MAV_CMD_MISSION_START, armed=True) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [MissionStartRequested()],
    )


def test_mission_start_during_a_running_mission_is_temporarily_rejected(
    pair: tuple[GroundStationLink, Gcs, Clock],
) -> None:
    upload_minimal_mission(pair[0], pair[1])
    assert command_result(pair, mavlink.MAV_CMD_MISSION_START, armed=True, mode=MissionMode.A) == (
        mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
        [],
    )


def test_mission_start_in_a_loiter_that_is_not_the_operators_hold_is_temporarily_rejected(
    pair: tuple[GroundStationLink, Gcs, Clock],
) -> None:
    upload_minimal_mission(pair[0], pair[1])
    assert command_result(pair, mavlink.MAV_CMD_MISSION_START, armed=True, mode=MissionMode.LOITER) == (
        mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
        [],
    )


def test_mission_start_in_the_operators_hold_is_accepted_as_a_resume(
    pair: tuple[GroundStationLink, Gcs, Clock],
) -> None:
    upload_minimal_mission(pair[0], pair[1])
    held = {"armed": True, "mode": MissionMode.LOITER, "operator_hold": True}
    assert command_result(pair, mavlink.MAV_CMD_MISSION_START, **held) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [ResumeRequested()],
    )


def test_a_loaded_mission_is_downloadable_and_startable(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    mission = waypoint_mission(link.geometry, ((0.0, 0.0), (700.0, 0.0)), (2.0, 2.0))
    link.load_mission(mission)
    assert command_result(pair, mavlink.MAV_CMD_MISSION_START, armed=True)[0] == mavlink.MAV_RESULT_ACCEPTED
    gcs.send(mavlink.MAVLink_mission_request_list_message(VID, AUTONOMY_COMPONENT_ID, 0))
    link.update(status())
    assert [m.count for m in of(gcs.receive(), "MISSION_COUNT")] == [2]
    gcs.send(mavlink.MAVLink_mission_request_int_message(VID, AUTONOMY_COMPONENT_ID, 1, 0))
    link.update(status())
    (item,) = of(gcs.receive(), "MISSION_ITEM_INT")
    north, east, _ = pymap3d.geodetic2ned(item.x * 1e-7, item.y * 1e-7, 0.0, LAT0, LON0, 0.0)
    assert (north, east, item.z) == pytest.approx((700.0, 0.0, -2.0), abs=0.02)
    assert item.command == mavlink.MAV_CMD_NAV_WAYPOINT


def test_a_waypoint_mission_is_what_its_upload_would_be() -> None:
    geometry = MissionGeometry(LAT0, LON0)
    mission = waypoint_mission(geometry, ((0.0, 0.0), (120.5, -40.25), (300.0, 10.0)))
    flat = [c for point in mission.waypoints_ned_m for c in point]
    assert flat == pytest.approx([0.0, 0.0, 120.5, -40.25, 300.0, 10.0], abs=0.02)
    assert mission.depths_m == (0.0, 0.0, 0.0) and mission.loiter_ned_m is None
    assert [i.seq for i in mission.items] == [0, 1, 2]
    with pytest.raises(ValueError, match="3 waypoints but 1 depths"):
        waypoint_mission(geometry, mission.waypoints_ned_m, (1.0,))


def test_do_set_mode_to_an_operator_mode_is_requested(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert command_result(pair, mavlink.MAV_CMD_DO_SET_MODE, flag, MissionMode.LOITER.value) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [ModeRequested(MissionMode.LOITER)],
    )


def test_do_set_mode_to_the_mode_the_vehicle_is_in_is_accepted_without_event(
    pair: tuple[GroundStationLink, Gcs, Clock],
) -> None:
    flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert command_result(
        pair, mavlink.MAV_CMD_DO_SET_MODE, flag, MissionMode.RECOVERY.value, mode=MissionMode.RECOVERY
    ) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [],
    )


def test_do_set_mode_loiter_in_a_loiter_not_held_puts_the_operators_hold_on(
    pair: tuple[GroundStationLink, Gcs, Clock],
) -> None:
    flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert command_result(
        pair, mavlink.MAV_CMD_DO_SET_MODE, flag, MissionMode.LOITER.value, mode=MissionMode.LOITER
    ) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [ModeRequested(MissionMode.LOITER)],
    )


def test_do_set_mode_loiter_in_the_operators_hold_is_accepted_without_event(
    pair: tuple[GroundStationLink, Gcs, Clock],
) -> None:
    flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    held = {"mode": MissionMode.LOITER, "operator_hold": True}
    assert command_result(pair, mavlink.MAV_CMD_DO_SET_MODE, flag, MissionMode.LOITER.value, **held) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [],
    )


@pytest.mark.parametrize(
    ("base_mode", "custom_mode"),
    [(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MissionMode.A.value), (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 42),
     (0, MissionMode.LOITER.value), (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1.5)],
    ids=["automaton-mode", "unknown-mode", "no-custom-flag", "fractional"],
)  # fmt: skip
def test_do_set_mode_denied(pair: tuple[GroundStationLink, Gcs, Clock], base_mode: float, custom_mode: float) -> None:
    assert command_result(pair, mavlink.MAV_CMD_DO_SET_MODE, base_mode, custom_mode) == (mavlink.MAV_RESULT_DENIED, [])


def test_return_to_launch_is_abort_and_surface(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    assert command_result(pair, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, armed=True, mode=MissionMode.B) == (
        mavlink.MAV_RESULT_ACCEPTED,
        [AbortRequested()],
    )


def test_get_home_position_sends_home_position(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, clock = pair
    link.update(status())
    gcs.receive()
    clock.t += 0.01
    gcs.command(mavlink.MAV_CMD_GET_HOME_POSITION)
    link.update(status())
    got = gcs.receive()
    assert acks(got) == [(mavlink.MAV_CMD_GET_HOME_POSITION, mavlink.MAV_RESULT_ACCEPTED)]
    assert len(of(got, "HOME_POSITION")) == 1


def test_get_home_position_without_home_fails(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    assert command_result(pair, mavlink.MAV_CMD_GET_HOME_POSITION, home_ned_m=None)[0] == mavlink.MAV_RESULT_FAILED


@pytest.mark.parametrize("command", [mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_DO_SET_SERVO, 31000])
def test_other_commands_are_unsupported(pair: tuple[GroundStationLink, Gcs, Clock], command: int) -> None:
    assert command_result(pair, command) == (mavlink.MAV_RESULT_UNSUPPORTED, [])


def test_command_int_is_handled_like_command_long(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    gcs.send(
        mavlink.MAVLink_command_int_message(
            VID, AUTONOMY_COMPONENT_ID, 0, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    assert link.update(status()) == [AbortRequested()]
    assert acks(gcs.receive()) == [(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_RESULT_ACCEPTED)]


def test_a_retransmitted_command_is_acked_again_without_a_second_event(
    pair: tuple[GroundStationLink, Gcs, Clock],
) -> None:
    link, gcs, _ = pair
    gcs.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, confirmation=0)
    gcs.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, confirmation=1)
    assert link.update(status()) == [AbortRequested()]
    assert len(acks(gcs.receive())) == 2


def test_a_command_for_another_system_is_ignored(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=VID + 1)
    assert link.update(status()) == []
    assert acks(gcs.receive()) == [] and link.counters["drop.not_for_us"] == 1


def test_counters_count_what_was_received_and_sent(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    link.update(status())
    assert link.counters["rx.COMMAND_LONG"] == 1 and link.counters["tx.COMMAND_ACK"] == 1
    assert link.counters["tx.HEARTBEAT"] == 1 and link.bytes_sent > 0


# -- robustness ----------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=300), max_size=5))
def test_arbitrary_bytes_never_raise(datagrams: list[bytes]) -> None:
    vehicle_end, gcs_end = memory_pair()
    link = make_link(vehicle_end, Clock())
    for d in datagrams:
        gcs_end.send(d)
    link.update(status())


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=1, max_size=60), st.integers(min_value=0, max_value=40))
def test_a_corrupted_valid_frame_never_raises(noise: bytes, at: int) -> None:
    vehicle_end, gcs_end = memory_pair()
    link = make_link(vehicle_end, Clock())
    frame = bytearray(
        mavlink.MAVLink_command_long_message(VID, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(new_codec(255, 190))
    )
    frame[at % len(frame) : at % len(frame) + len(noise)] = noise
    gcs_end.send(bytes(frame))
    link.update(status())


def test_bad_bytes_are_counted(pair: tuple[GroundStationLink, Gcs, Clock]) -> None:
    link, gcs, _ = pair
    gcs.transport.send(b"\x00\x01garbage")
    link.update(status())
    assert link.counters["drop.bad_data"] >= 1


# -- over real UDP, and from a config ------------------------------------------------------


def test_over_udp_loopback_heartbeat_and_command_ack() -> None:
    clock = Clock()
    with UdpTransport(bind=UdpAddress("127.0.0.1", 0)) as vehicle_end:
        link = make_link(vehicle_end, clock)
        with UdpTransport(peer=vehicle_end.local_address) as gcs_end:
            gcs = Gcs(gcs_end)
            gcs.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
            gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            events: list[Any] = []
            got: list[Any] = []
            for _ in range(200):
                events += link.update(status())
                got += gcs.receive()
                if acks(got):
                    break
                clock.t += 0.01
            assert events == [ArmChanged(True)]
            assert acks(got) == [(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED)]
            assert of(got, "HEARTBEAT")[0].type == mavlink.MAV_TYPE_SUBMARINE
            assert link.gcs_last_heard_s is not None


def test_from_config_opens_udp_and_reads_the_key_file(tmp_path: Path) -> None:
    (tmp_path / "gcs.key").write_text('passphrase = "sesame"\n')
    config = GcsLinkConfig(bind="127.0.0.1:0", signing_key_file="gcs.key")
    with GroundStationLink.from_config(
        config, vehicle_id=VID, origin_lat_deg=LAT0, origin_lon_deg=LON0, params=small_store(),
        clock=Clock(), wall_clock_s=lambda: WALL, base_dir=tmp_path,
    ) as link:  # fmt: skip
        assert isinstance(link.transport, UdpTransport)
        assert link.counters == {}


def test_config_needs_an_address() -> None:
    with pytest.raises(ValidationError, match="bind, peer"):
        GcsLinkConfig.model_validate({})


def test_config_refuses_a_bad_address() -> None:
    with pytest.raises(ValidationError, match="HOST:PORT"):
        GcsLinkConfig.model_validate({"peer": "localhost"})
