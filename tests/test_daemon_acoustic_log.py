"""The daemon's acoustic frames in its flight log: every frame sent and heard, decoded, the refused ones too."""

from __future__ import annotations

from pathlib import Path

from autonomy.daemon.acoustic_log import LoggedAcousticTransport, message_record
from autonomy.flightlog.summary import summarise
from autonomy.flightlog.topics import ACOUSTIC_RX, ACOUSTIC_TX, VehicleLog
from bridge.acoustic.codec import FrameCodec
from bridge.acoustic.messages import NavHealth, NavMessage
from bridge.acoustic.transport import MemoryAcousticTransport
from bridge.flightlog import FlightLogReader

NAV = NavMessage(12.0, 30.0, -6.0, 0.25, 1.5, 42.0, 3, NavHealth.OK)


def test_a_message_is_logged_by_its_type_name_and_fields() -> None:
    record = message_record(NAV)
    assert record["type"] == "NAV" and record["x_m"] == 30.0 and record["health"] == 0


def test_frames_sent_heard_and_refused_are_in_the_flight_log(tmp_path: Path) -> None:
    codec = FrameCodec(32)
    inner = MemoryAcousticTransport(1)
    path = tmp_path / "v1.mcap"
    with VehicleLog.open(path, vehicle_id=1) as log:
        link = LoggedAcousticTransport(inner, log, 1, FrameCodec(32), clock=lambda: 20.0)
        link.send(codec.encode(1, 5, [NAV]), 12.0)
        heard = codec.encode(3, 9, [NAV])
        inner.deliver(heard)
        inner.deliver(b"\x00" * 32)  # noise: fails the CRC
        arrivals = link.receive()
        assert [a.frame for a in arrivals] == [heard, b"\x00" * 32]  # handed on unchanged, refused ones too
        assert inner.take_sent() == [(12.0, codec.encode(1, 5, [NAV]))]
    with FlightLogReader(path) as reader:
        frames = [m for m in reader.messages([ACOUSTIC_TX, ACOUSTIC_RX])]
    tx, rx, noise = (m.payload for m in frames)
    assert (tx["direction"], tx["source_id"], tx["sequence"], tx["t_s"]) == ("tx", 1, 5, 12.0)
    assert (rx["direction"], rx["source_id"], rx["sequence"], rx["t_s"]) == ("rx", 3, 9, 20.0)
    assert rx["messages"][0]["type"] == "NAV" and rx["messages"][0]["progress_m"] == 42.0
    assert (noise["accepted"], noise["reject_cause"], noise["source_id"]) == (False, "crc", 0)
    summary = summarise([path]).vehicles[0].acoustic
    assert (summary.frames_sent, summary.frames_received) == (1, 2)
