"""Flight logs: write and read back, Foxglove schemas, truncation, kills, summary, plot, export."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import replace
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, IndexType, Writer

from autonomy.control.types import ControlDecision, ControlStatus, DecisionReason
from autonomy.estimation.ekf import Health
from autonomy.flightlog import TOPICS, LogLevel, VehicleLog, export_csv, format_summary, summarise
from autonomy.flightlog import topics as T  # noqa: N812 (short: the topic names are read as T.POSE)
from autonomy.records import CircleObstacle, Estimate
from bridge.errors import InputError, RasauvError
from bridge.flightlog import FlightLogReader, FlightLogWriter, LogFileError, log_topics, read_log
from bridge.flightlog.schemas import ESTIMATOR_STATE
from bridge.flightlog.writer import _finite, _json_default, _McapWriter, encode_payload
from bridge.records import (
    ActuatorCommand,
    ActuatorFault,
    ActuatorFrame,
    AhrsFrame,
    ContactFrame,
    DepthState,
    DepthStateFrame,
    DvlFrame,
    GpsFrame,
    MissionMode,
    RangeFrame,
)

OBSTACLE = CircleObstacle((60.0, 5.0), 20.0, 4.0)
_FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _decision(t: float, relooked: bool = True, compute_ms: float = 0.1, n_feasible: int = 30) -> ControlDecision:
    reason = DecisionReason.PERIOD if relooked else DecisionReason.HELD
    return ControlDecision(
        t, 1200.0, 0.01, ControlStatus.OK, relooked, reason, 3, 1.0, math.nan, n_feasible, compute_ms
    )


def _write_every_topic(log: VehicleLog) -> None:
    log.log_mode(0.0, MissionMode.A, "line")
    log.log_estimate(Estimate(0.5, 1.0, 2.0, 0.1, 1.5, 0.0, 0.0, position_std_m=1.5), Health.OK)
    log.log_decision(_decision(0.5))
    log.log_command(ActuatorCommand(0.5, 1200.0, 0.01))
    log.log_frames(
        [
            DvlFrame(0.5, 1.5, 0.01),
            AhrsFrame(0.5, 0.1, 0.0),
            GpsFrame(0.5, 41.18, -8.70, 2.0),
            RangeFrame(0.5, 0.2, None, 60.0),
            ActuatorFrame(0.5, 1190.0, 0.009, ActuatorFault.RUDDER),
            DepthStateFrame(0.5, DepthState.SURFACED),
            ContactFrame(0.5, 2, 0.3),
        ]
    )
    log.log_obstacles(0.6, [OBSTACLE], [0.9])
    log.log_acoustic(0.7, "tx", 1, 32, [{"type": "NAV", "x_m": 1.0}], sequence=4)
    log.log_acoustic(0.8, "rx", 2, 32, [{"type": "NAV", "x_m": 9.0}], sequence=7)
    log.log_gcs_command(0.9, "mavlink", "MISSION_START", {"seq": 0})
    log.log_event(1.0, LogLevel.ERROR, "rudder fault")
    log.log_timing(1.0, {"controller": {"ticks": 10, "mean_ms": 1.0, "p99_ms": 2.0, "max_ms": 3.0, "overruns": 0}}, 0)


@pytest.fixture
def every_topic(tmp_path: Path) -> Path:
    path = tmp_path / "v1.mcap"
    with VehicleLog.open(path, vehicle_id=1, name="remus-1") as log:
        _write_every_topic(log)
    return path


def _synthetic(path: Path, seconds: float = 100.0, speed_mps: float = 1.5, vehicle_id: int = 1) -> None:
    """A straight run north at ``speed_mps``: A for the first 40 s, then B."""
    with VehicleLog.open(path, vehicle_id=vehicle_id) as log:
        log.log_mode(0.0, MissionMode.A, "line")
        n = round(seconds / 0.1)
        for i in range(n + 1):
            t = round(i * 0.1, 9)
            if i == 400:
                log.log_mode(t, MissionMode.B, "wedge")
            est = Estimate(t, speed_mps * t, 5.0 * vehicle_id, 0.0, speed_mps, 0.0, 0.0, position_std_m=1.0 + t / 100)
            log.log_estimate(est, Health.OK if i % 4 else Health.DEGRADED)
            log.log_decision(_decision(t, relooked=i % 5 == 0, compute_ms=0.1 + (i % 10) / 100, n_feasible=20 + i % 7))
            log.log_command(ActuatorCommand(t, 1200.0, 0.0))
            if i % 50 == 0:
                log.log_acoustic(t, "tx", vehicle_id, 32)


def test_every_topic_reads_back_as_written(every_topic: Path) -> None:
    messages = list(read_log(every_topic))
    assert {m.topic for m in messages} == set(TOPICS)
    by_topic = {m.topic: m for m in messages}
    est = by_topic[T.ESTIMATE]
    assert est.t_s == 0.5 and est.payload["x_m"] == 1.0 and est.payload["health"] == "ok"
    assert by_topic[T.DECISION].payload["cost_min"] is None  # NaN is written as null
    assert by_topic[T.SENSOR_RANGE].payload["range_m"] is None
    assert by_topic[T.ACTUATORS].payload["fault_names"] == ["RUDDER"]
    assert by_topic[T.MODE].payload["mode"] == "A" and by_topic[T.MODE].payload["pattern"] == "line"
    assert by_topic[T.ACOUSTIC_RX].payload["messages"] == [{"type": "NAV", "x_m": 9.0}]
    assert T.obstacles_from_payload(by_topic[T.OBSTACLES].payload) == [OBSTACLE]
    assert by_topic[T.SENSOR_CONTACT].payload == {"t_s": 0.5, "other_vehicle_id": 2, "penetration_m": 0.3}


def test_pose_fix_scene_and_log_topics_carry_foxglove_schema_names(every_topic: Path) -> None:
    schemas = log_topics(every_topic)
    assert schemas[T.POSE] == "foxglove.PoseInFrame"
    assert schemas[T.FIX] == "foxglove.LocationFix"
    assert schemas[T.OBSTACLES] == "foxglove.SceneUpdate"
    assert schemas[T.LOG] == "foxglove.Log"
    assert schemas[T.ESTIMATE] == "rasauv.EstimatorState"


def test_the_pose_is_in_enu_with_the_heading_as_yaw(every_topic: Path) -> None:
    pose = next(m for m in read_log(every_topic, [T.POSE])).payload
    assert pose["frame_id"] == "enu"
    assert pose["pose"]["position"] == {"x": 2.0, "y": 1.0, "z": 0.0}  # east, north
    q = pose["pose"]["orientation"]
    assert math.isclose(2 * math.atan2(q["z"], q["w"]), math.pi / 2 - 0.1)
    assert pose["timestamp"] == {"sec": 0, "nsec": 500_000_000}


def test_the_vehicle_is_named_in_the_file_metadata(every_topic: Path) -> None:
    with FlightLogReader(every_topic) as reader:
        for _ in reader.messages():
            pass
        assert reader.metadata[T.VEHICLE_METADATA]["vehicle_id"] == "1"
        assert reader.complete and not reader.truncated


def test_a_file_cut_in_half_reads_up_to_the_cut(tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    _synthetic(whole)
    cut = tmp_path / "cut.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with FlightLogReader(cut) as reader:
        got = list(reader.messages())
        assert reader.truncated and reader.truncation
    full = list(read_log(whole))
    assert 0 < len(got) < len(full)
    assert got == full[: len(got)]  # a clean prefix: whole chunks, nothing garbled


def test_a_file_cut_in_half_still_summarises(tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    _synthetic(whole)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    v = summarise([cut]).vehicles[0]
    assert v.truncated
    assert 20.0 < v.duration_s < 90.0
    assert "TRUNCATED" in format_summary(summarise([cut]))


def test_chunks_close_on_log_time(tmp_path: Path) -> None:
    path = tmp_path / "chunks.mcap"
    with FlightLogWriter(path, {"/e": ESTIMATOR_STATE}, chunk_interval_s=1.0) as w:
        for i in range(101):
            w.write("/e", i * 0.1, {"t_s": i * 0.1})
        assert w.stats().chunks == 9  # a chunk of 1 s closes on the message 1 s past its first (11 messages)


@_FAST
@given(
    st.lists(
        st.tuples(
            st.integers(1, 4),  # channel
            st.integers(-5_000_000, 100_000_000),  # log time step (ns): now and then backwards
            st.binary(max_size=120),
            st.integers(0, 2**32 - 1),  # sequence
            st.integers(0, 19).map(lambda k: k == 0),  # flush after it (now and then: chunks must fill too)
        ),
        max_size=120,
    ),
    st.sampled_from([IndexType.ALL, IndexType.ALL & ~IndexType.MESSAGE, IndexType.NONE]),
    st.sampled_from([4 * 1024 * 1024, 300]),
)
def test_the_writer_writes_the_bytes_mcaps_own_writer_writes(
    messages: list[tuple[int, int, bytes, int, bool]], index_types: IndexType, chunk_size: int
) -> None:
    def write(writer_class: type[Writer]) -> bytes:
        out = io.BytesIO()
        writer = writer_class(out, chunk_size=chunk_size, compression=CompressionType.ZSTD, index_types=index_types)
        writer.start(profile="", library="rasauv")
        schema = writer.register_schema(name="s", encoding="jsonschema", data=b"{}")
        for topic in ("/a", "/b", "/c", "/d"):
            writer.register_channel(topic=topic, message_encoding="json", schema_id=schema)
        t_ns = 0
        for channel, step, data, sequence, flush in messages:
            t_ns = max(0, t_ns + step)
            writer.add_message(channel, t_ns, data, t_ns + 1, sequence)
            if flush:
                writer.flush()  # type: ignore[no-untyped-call]
        writer.finish()  # type: ignore[no-untyped-call]
        return out.getvalue()

    assert write(_McapWriter) == write(Writer)


def test_an_unchunked_writer_falls_back_to_mcaps_own_add_message() -> None:
    def write(writer_class: type[Writer]) -> bytes:
        out = io.BytesIO()
        writer = writer_class(out, use_chunking=False)
        writer.start(profile="", library="rasauv")
        channel = writer.register_channel(topic="/a", message_encoding="json", schema_id=0)
        for i in range(5):
            writer.add_message(channel, i, b"{}", i)
        writer.finish()  # type: ignore[no-untyped-call]
        return out.getvalue()

    assert write(_McapWriter) == write(Writer)


class _Colour(Enum):
    RED = "red"


_PAYLOADS: list[dict[str, Any]] = [
    {"t_s": 0.1, "x": 1.0, "n": 3, "ok": True, "name": 'A \u00e9 "q"', "none": None},
    {"t_s": 1e-300, "big": 1.7976931348623157e308, "neg": -0.0, "f32": float(np.float32(0.02))},
    {"nan": math.nan, "inf": math.inf, "ninf": -math.inf, "list": [1.0, math.nan, {"deep": math.inf}]},
    {"np": np.float64(-3.7954934286914987), "i64": np.int64(7), "f32": np.float32(0.5), "b": np.bool_(True)},
    {"enum": _Colour.RED, "health": Health.OK, "mode": MissionMode.A, "nested": {"a": [{"b": (1, 2)}]}},
    {},
]


@pytest.mark.parametrize("payload", _PAYLOADS)
def test_payloads_encode_as_json_dumps_with_non_finite_numbers_as_null(payload: dict[str, Any]) -> None:
    def reference(value: Any) -> bytes:
        try:
            text = json.dumps(value, separators=(",", ":"), allow_nan=False, default=_json_default)
        except ValueError:
            text = json.dumps(_finite(value), separators=(",", ":"), allow_nan=False, default=_json_default)
        return text.encode()

    assert encode_payload(payload) == reference(payload)


def test_a_payload_json_cannot_carry_is_a_type_error() -> None:
    with pytest.raises(TypeError):
        encode_payload({"x": object()})


@pytest.mark.parametrize("bits", range(8))
def test_fault_names_are_the_flags_set(bits: int) -> None:
    faults = ActuatorFault(bits)
    names = T.frame_payload(ActuatorFrame(0.0, 0.0, 0.0, faults))["fault_names"]
    assert names == [f.name for f in ActuatorFault if f and f in faults]


def test_a_file_that_is_not_mcap_raises_a_project_error_naming_it(tmp_path: Path) -> None:
    bogus = tmp_path / "notes.mcap"
    bogus.write_text("these are not the logs you are looking for")
    with pytest.raises(RasauvError, match=r"notes\.mcap"):
        list(read_log(bogus))


def test_a_missing_file_raises_log_file_error(tmp_path: Path) -> None:
    with pytest.raises(LogFileError, match=r"absent\.mcap"):
        list(read_log(tmp_path / "absent.mcap"))


def test_writing_an_unregistered_topic_is_refused(tmp_path: Path) -> None:
    with FlightLogWriter(tmp_path / "x.mcap", {"/e": ESTIMATOR_STATE}) as w, pytest.raises(InputError, match="/nope"):
        w.write("/nope", 0.0, {})


def test_a_full_threaded_queue_drops_and_counts_instead_of_blocking(tmp_path: Path) -> None:
    with FlightLogWriter(tmp_path / "q.mcap", {"/e": ESTIMATOR_STATE}, threaded=True, queue_size=5, poll_s=10.0) as w:
        accepted = [w.write("/e", i * 0.1, {"t_s": i * 0.1}) for i in range(8)]
        assert accepted == [True] * 5 + [False] * 3
        assert w.stats().dropped == 3
    assert len(list(read_log(tmp_path / "q.mcap"))) == 5  # the queued ones are written on close


def test_the_summary_matches_a_run_of_known_distance_and_mode_times(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _synthetic(path, seconds=100.0, speed_mps=1.5)
    v = summarise([path]).vehicles[0]
    assert v.vehicle_id == 1 and not v.truncated
    assert v.duration_s == pytest.approx(100.0)
    assert v.distance_m == pytest.approx(150.0)
    assert v.mode_time_s == pytest.approx({"A": 40.0, "B": 60.0})
    assert v.estimator.position_std_max_m == pytest.approx(2.0)
    assert v.estimator.health_fractions["degraded"] == pytest.approx(251 / 1001)
    assert v.controller.steps == 1001 and v.controller.relookups == 201
    assert v.controller.feasible_min == 20
    assert v.controller.step_ms_max == pytest.approx(0.15)
    assert v.acoustic.frames_sent == 21 and v.acoustic.bytes_sent == 21 * 32  # every 5 s, 0 to 100 s


def test_the_summary_counts_faults_and_acoustic_receptions(every_topic: Path) -> None:
    v = summarise([every_topic]).vehicles[0]
    assert v.faults == 2  # the ERROR line and the rudder fault's onset
    assert v.events == {"ERROR": 1}
    assert v.acoustic.frames_received == 1 and v.acoustic.bytes_received == 32
    assert set(v.as_dict()) >= {"duration_s", "distance_m", "mode_time_s", "estimator", "controller", "acoustic"}


def test_the_summary_of_a_closed_loop_flight_matches_its_record(tmp_path: Path, params: object) -> None:
    from autonomy.bench.control import QUICK_SCALE, _cases, fly
    from autonomy.control import make_controller
    from autonomy.lookup.tables import ensure_tables
    from vehicle_model import VehicleParams

    assert isinstance(params, VehicleParams)
    case = replace(_cases(QUICK_SCALE)["straight"], timeout_margin_s=5.0)
    path = tmp_path / "fly.mcap"
    with VehicleLog.open(path, vehicle_id=3) as log:
        rec = fly(case, make_controller("los_pid", ensure_tables(), params.coefficients), params, "ekf", log=log)
    v = summarise([path]).vehicles[0]
    est = rec.estimates
    flown = float(
        sum(math.hypot(est[0, i + 1] - est[0, i], est[1, i + 1] - est[1, i]) for i in range(est.shape[1] - 1))
    )
    assert v.controller.steps == rec.decisions
    assert v.duration_s == pytest.approx(float(rec.t_s[-1] - rec.t_s[0]), abs=0.06)
    assert v.distance_m == pytest.approx(flown, rel=1e-9)
    assert v.estimator.health_fractions.get("ok", 0.0) > 0.9


def test_the_plot_is_a_png_of_some_size(tmp_path: Path) -> None:
    import matplotlib.image

    from autonomy.flightlog.plot import plot

    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    _synthetic(a, seconds=60.0, vehicle_id=1)
    _synthetic(b, seconds=60.0, vehicle_id=2)
    out = plot([a, b], tmp_path / "fleet.png", path_waypoints=[(0.0, 0.0), (100.0, 0.0)], obstacles=[OBSTACLE])
    assert out.stat().st_size > 30_000
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 400 and image.shape[1] > 600


def test_the_plot_draws_the_polygon_obstacles_it_is_given(tmp_path: Path) -> None:
    import matplotlib.image

    from autonomy.flightlog.plot import plot

    a = tmp_path / "a.mcap"
    _synthetic(a, seconds=60.0, vehicle_id=1)
    wall = [(40.0, -20.0), (40.0, 20.0), (45.0, 20.0), (45.0, -20.0)]

    def reddish(png: Path) -> int:
        rgb = matplotlib.image.imread(png)[..., :3]
        return int(((rgb[..., 0] > 0.85) & (rgb[..., 1] < 0.8) & (rgb[..., 2] < 0.8)).sum())

    bare = plot([a], tmp_path / "bare.png", obstacles=[])
    walled = plot([a], tmp_path / "walled.png", obstacles=[], polygons=[wall])
    assert reddish(walled) > reddish(bare) + 500


def test_export_writes_a_header_and_one_row_per_message(every_topic: Path, tmp_path: Path) -> None:
    buffer = io.StringIO()
    assert export_csv(every_topic, T.POSE, buffer) == 1
    rows = list(csv.reader(io.StringIO(buffer.getvalue())))
    assert rows[0][:3] == ["log_time_s", "timestamp.sec", "timestamp.nsec"]
    assert "pose.position.x" in rows[0] and len(rows) == 2
    out = tmp_path / "decisions.csv"
    assert export_csv(every_topic, T.DECISION, out) == 1
    assert out.read_text().splitlines()[0].startswith("log_time_s,t_s,rpm")


def test_export_of_an_unknown_topic_names_the_topics_there_are(every_topic: Path) -> None:
    with pytest.raises(InputError, match="/estimate"):
        export_csv(every_topic, "/nope", io.StringIO())


@pytest.mark.slow
def test_a_killed_writer_loses_at_most_about_a_second(tmp_path: Path) -> None:
    from autonomy.bench.logging import kill_writer

    result = kill_writer(tmp_path / "killed.mcap", after_s=2.5)
    assert result.truncated
    assert result.recovered_until_s is not None and result.messages_recovered > 0
    assert result.lost_s <= 1.25  # the open chunk (1 s of log) and the step being written


def test_a_walls_parts_read_back_with_their_obstacles_id() -> None:
    parts = [CircleObstacle((100.0, e), 4.2, 4.7, obstacle_id=7) for e in (0.0, 5.7, 11.3)]
    assert T.obstacles_from_payload(T.obstacles_payload(1.0, [*parts, OBSTACLE])) == [*parts, OBSTACLE]
