"""The scenario's ``[[faults]]`` in the lockstep simulator: what each does where, and the record of it.

:class:`FaultPlan` turns the validated entries into the emulation layer's own
declarations, each applied where the fault lives (``config/scenarios/README.md``
has the operator's view):

- ``dvl_dropout`` and ``gps_jump``: :class:`~vehicle_model.SensorFault` s of the
  vehicle's DVL (a dropout) and GPS (a bias of (north, east) metres on the fix);
- ``acoustic_loss``: a :class:`~vehicle_model.acoustic_channel.LossWindow` of the channel;
- ``stuck_rudder``: the emulator's :class:`~vehicle_model.StuckRudder`;
- ``malformed_frames``: one :class:`~vehicle_model.wire_noise.MalformedFrames` per
  receiving end: each vehicle's board wire both ways (the autonomy's end and the
  board's end) and each vehicle's acoustic modem;
- ``daemon_crash``: carried out by the simulator itself (:mod:`autonomy.sim`), which
  asks :meth:`FaultPlan.crashes` when.

Randomness: fault ``i`` draws from ``SeedSequence([seed, FAULT_STREAM, i])``,
spawned once per receiving end in a fixed order, so a run is reproducible and
a fault changes no other random stream (the emulators' and the channel's are
seeded as before; a faultless run is the run it always was).

:meth:`FaultPlan.records` reports each fault as scheduled, when it was active
and what it did; the simulator supplies the counts it alone sees.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from autonomy.scenario import (
    AcousticLossFault,
    DaemonCrashFault,
    DvlDropoutFault,
    Fault,
    GpsJumpFault,
    MalformedFramesFault,
    Scenario,
    StuckRudderFault,
    fault_end_s,
)
from vehicle_model import FaultKind, SensorFault, StuckRudder
from vehicle_model.acoustic_channel import LossWindow
from vehicle_model.wire_noise import MAVLINK_MAGIC, MalformedFrames, acoustic_accepts, mavlink_accepts

__all__ = ["FAULT_STREAM", "RECEIVERS", "FaultPlan", "Receiver"]

FAULT_STREAM = 4242
"""The second word of every fault's SeedSequence: apart from the emulators' ([seed, id]) and the channel's."""

Receiver = Literal["mavlink.autonomy", "mavlink.board", "acoustic"]
RECEIVERS: tuple[Receiver, ...] = ("mavlink.autonomy", "mavlink.board", "acoustic")
"""The receiving ends of one vehicle's wires: the autonomy's end of the board's MAVLink (frames from the
board), the board's end (commands from the autonomy), and its acoustic modem."""
_MAVLINK_MAX_BYTES = 280  # a MAVLink 2 packet: 12 header + 255 payload + 2 CRC + 13 signature


@dataclass(frozen=True)
class _Noise:
    fault_index: int
    vehicle: int
    receiver: Receiver
    frames: MalformedFrames


class FaultPlan:
    """The faults of one run, as the emulators, the channel and the wires take them."""

    def __init__(self, scenario: Scenario, seed: int) -> None:
        self.faults: tuple[Fault, ...] = tuple(scenario.faults)
        ids = sorted(v.id for v in scenario.vehicles)
        self._sensor: dict[int, SensorFault] = {}
        for i, f in enumerate(self.faults):
            if isinstance(f, DvlDropoutFault):
                self._sensor[i] = SensorFault(FaultKind.DROPOUT, f.at_s, f.at_s + f.duration_s)
            elif isinstance(f, GpsJumpFault):
                offset = (float(f.offset_m[0]), float(f.offset_m[1]))
                self._sensor[i] = SensorFault(FaultKind.BIAS, f.at_s, f.at_s + f.duration_s, offset)
        self._noise: list[_Noise] = []
        for i, f in enumerate(self.faults):
            if isinstance(f, MalformedFramesFault):
                self._noise.extend(self._malformed(i, f, ids, seed, scenario.comms.frame_bytes))

    @staticmethod
    def _malformed(i: int, f: MalformedFramesFault, ids: Sequence[int], seed: int, frame_bytes: int) -> list[_Noise]:
        receivers = [r for r in RECEIVERS if r.split(".", 1)[0] in f.wires]
        ends = [(vid, r) for vid in ids for r in receivers]
        children = np.random.SeedSequence([seed, FAULT_STREAM, i]).spawn(len(ends))
        out = []
        for (vid, r), child in zip(ends, children, strict=True):
            rng = np.random.default_rng(child)
            end = f.at_s + f.duration_s
            if r == "acoustic":
                # up to a few bytes past the frame size, so that the length check is exercised too
                accepts, max_bytes, magic = acoustic_accepts(frame_bytes), frame_bytes + 8, b""
            else:
                accepts, max_bytes, magic = mavlink_accepts, _MAVLINK_MAX_BYTES, MAVLINK_MAGIC
            frames = MalformedFrames(f.at_s, end, f.rate_hz, rng, accepts, max_bytes, magic)
            out.append(_Noise(i, vid, r, frames))
        return out

    # ------------------------------------------------------------ what each layer takes

    def dvl_faults(self, vehicle_id: int) -> tuple[SensorFault, ...]:
        return self._sensor_faults(vehicle_id, DvlDropoutFault)

    def gps_faults(self, vehicle_id: int) -> tuple[SensorFault, ...]:
        return self._sensor_faults(vehicle_id, GpsJumpFault)

    def _sensor_faults(self, vehicle_id: int, kind: type[DvlDropoutFault | GpsJumpFault]) -> tuple[SensorFault, ...]:
        out = []
        for i, sf in self._sensor.items():
            f = self.faults[i]
            if isinstance(f, kind) and f.vehicle == vehicle_id:
                out.append(sf)
        return tuple(out)

    def stuck_rudder(self, vehicle_id: int) -> StuckRudder | None:
        for f in self.faults:
            if isinstance(f, StuckRudderFault) and f.vehicle == vehicle_id:
                return StuckRudder(f.at_s, math.radians(f.angle_deg))
        return None

    def loss_windows(self) -> tuple[LossWindow, ...]:
        return tuple(
            LossWindow(f.at_s, f.at_s + f.duration_s, f.probability)
            for f in self.faults
            if isinstance(f, AcousticLossFault)
        )

    def noise(self, vehicle_id: int, receiver: Receiver) -> list[MalformedFrames]:
        """The malformed frames due at one receiving end (none without a malformed_frames fault on its wire)."""
        return [n.frames for n in self._noise if n.vehicle == vehicle_id and n.receiver == receiver]

    def crashes(self) -> list[tuple[int, DaemonCrashFault]]:
        """(fault index, fault) of every daemon crash, in the order of the file."""
        return [(i, f) for i, f in enumerate(self.faults) if isinstance(f, DaemonCrashFault)]

    # ------------------------------------------------------------ the record

    def records(
        self,
        sim_t_s: float,
        sensor_counts: Mapping[int, Mapping[SensorFault, int]],
        window_counters: Sequence[Counter[str]],
        crash_records: Mapping[int, dict[str, Any]],
        commands_overridden: Mapping[int, int],
    ) -> list[dict[str, Any]]:
        """One record per fault: ``kind``, ``scheduled`` (the entry as in the file), ``active_from_s`` and
        ``active_until_s`` (None when the run ended before it started) and ``effect`` (what it did).

        ``sensor_counts``: per vehicle, each declared sensor fault's affected samples; ``window_counters``:
        the channel's per loss window; ``crash_records``: per crash fault index, the simulator's own record
        (active times and effect); ``commands_overridden``: per vehicle, its emulator's count.
        """
        out = []
        windows = iter(window_counters)
        for i, f in enumerate(self.faults):
            record: dict[str, Any] = {"kind": f.kind, "scheduled": f.model_dump(mode="json")}
            started = f.at_s <= sim_t_s
            record["active_from_s"] = f.at_s if started else None
            record["active_until_s"] = min(fault_end_s(f), sim_t_s) if started else None
            if isinstance(f, DvlDropoutFault):
                record["effect"] = {"samples_dropped": sensor_counts[f.vehicle].get(self._sensor[i], 0)}
            elif isinstance(f, GpsJumpFault):
                record["effect"] = {"fixes_offset": sensor_counts[f.vehicle].get(self._sensor[i], 0)}
            elif isinstance(f, AcousticLossFault):
                counts = next(windows)
                lost = {k.split(".", 1)[1]: n for k, n in sorted(counts.items()) if k.startswith("lost.")}
                record["effect"] = {
                    "receptions_in_range": counts.get("in_water", 0),
                    "delivered": counts.get("delivered", 0),
                    "lost": lost,
                }
            elif isinstance(f, StuckRudderFault):
                record["effect"] = {"commands_overridden": commands_overridden.get(f.vehicle, 0)}
            elif isinstance(f, MalformedFramesFault):
                record["effect"] = self._injected(i)
            else:
                record.update(crash_records.get(i, {"active_from_s": None, "active_until_s": None, "effect": {}}))
            out.append(record)
        return out

    def _injected(self, fault_index: int) -> dict[str, Any]:
        per_end: dict[str, dict[str, int]] = {}
        kinds: Counter[str] = Counter()
        for n in self._noise:
            if n.fault_index != fault_index:
                continue
            per_end.setdefault(str(n.vehicle), {})[n.receiver] = n.frames.counters["injected"]
            for kind in ("garbage", "bit_flip", "truncated"):
                kinds[kind] += n.frames.counters[kind]
        total = sum(sum(ends.values()) for ends in per_end.values())
        return {"frames_injected": total, "by_kind": dict(kinds), "injected": per_end}
