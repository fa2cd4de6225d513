"""The emulator's truth log: where the vehicle really was, and what it touched, for scoring a real-time run.

Part of the emulation layer, like the truth feed (:mod:`vehicle_model.truth_feed`):
nothing on a vehicle writes or reads it.  ``rasauv emulate`` with a
``truth_log`` writes one MCAP file (the project's flight-log writer, JSON in
ZSTD chunks, closed on time so a killed emulator loses at most a second):

- ``/truth`` (``rasauv.TruthState``) every ``TRUTH_LOG_PERIOD_S``: ``utc_s`` (and ``t_s``, the emulator's clock),
  north and east (m, the scenario's frame), heading (rad), the nominal depth
  (m, :attr:`~vehicle_model.emulator.EmulatedVehicle.nominal_depth_m`) and the
  depth state;
- ``/truth/contact`` (``rasauv.ContactFrame``): every contact as it began.

Log times are UTC (ns), the one clock a fleet's processes share: the
emulator has no mission clock, and ``rasauv fleet report`` takes the
fleet's epoch off to put the truth on the vehicles' mission time.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bridge.flightlog.reader import read_log
from bridge.flightlog.schemas import CONTACT_FRAME, TRUTH_STATE
from bridge.flightlog.writer import FlightLogWriter
from bridge.records import ContactFrame, DepthState

__all__ = ["TRUTH_LOG_PERIOD_S", "TruthLog", "TruthTrack", "read_truth_log"]

TRUTH_LOG_PERIOD_S = 0.1
"""As often as the simulator scores (its control tick): a 1 m contact distance is 0.3 m of travel at 3 m/s."""
TRUTH = "/truth"
TRUTH_CONTACT = "/truth/contact"
TOPICS = {TRUTH: TRUTH_STATE, TRUTH_CONTACT: CONTACT_FRAME}


class TruthLog:
    """Write one emulated vehicle's truth log (close it, or the last second may be lost)."""

    def __init__(self, path: str | os.PathLike[str], vehicle_id: int) -> None:
        meta = {"rasauv.truth": {"vehicle_id": str(vehicle_id)}}
        self._writer = FlightLogWriter(path, TOPICS, metadata=meta)
        self._next_utc_s = -math.inf

    def state(
        self, utc_s: float, t_s: float, pose: tuple[float, float, float], depth_m: float, depth: DepthState
    ) -> None:
        """The true state at ``utc_s`` (``t_s`` on the emulator's own clock; ``pose`` north m, east m, heading
        rad); written only once per TRUTH_LOG_PERIOD_S."""
        if utc_s < self._next_utc_s:
            return
        self._next_utc_s = utc_s + TRUTH_LOG_PERIOD_S
        north_m, east_m, heading_rad = pose
        payload = {
            "t_s": t_s,
            "utc_s": utc_s,
            "north_m": north_m,
            "east_m": east_m,
            "heading_rad": heading_rad,
            "depth_m": depth_m,
            "depth_state": str(depth),
        }
        self._writer.write(TRUTH, utc_s, payload)

    def contact(self, utc_s: float, frame: ContactFrame) -> None:
        payload = {"t_s": frame.t_s, "other_vehicle_id": frame.other_vehicle_id, "penetration_m": frame.penetration_m}
        self._writer.write(TRUTH_CONTACT, utc_s, payload)

    def close(self) -> None:
        self._writer.close()


@dataclass(frozen=True)
class TruthTrack:
    """One vehicle's truth log read back: (S,) arrays in time order, and its contacts (UTC s, frame)."""

    utc_s: NDArray[np.float64]
    north_m: NDArray[np.float64]
    east_m: NDArray[np.float64]
    depth_m: NDArray[np.float64]
    contacts: tuple[tuple[float, ContactFrame], ...]

    @property
    def ne_m(self) -> NDArray[np.float64]:
        """(S, 2) north, east (m)."""
        out: NDArray[np.float64] = np.column_stack([self.north_m, self.east_m])
        return out


def read_truth_log(path: str | os.PathLike[str]) -> TruthTrack:
    """A truth log as arrays; a file cut short is read to its last whole chunk, a bad sample is skipped."""
    rows: list[tuple[float, float, float, float]] = []
    contacts: list[tuple[float, ContactFrame]] = []
    for m in read_log(path, TOPICS):
        p = m.payload
        try:
            if m.topic == TRUTH:
                row = (float(p["utc_s"]), float(p["north_m"]), float(p["east_m"]), float(p["depth_m"]))
                if all(math.isfinite(v) for v in row):
                    rows.append(row)
            else:
                other = p["other_vehicle_id"]
                frame = ContactFrame(float(p["t_s"]), None if other is None else int(other), float(p["penetration_m"]))
                contacts.append((m.t_s, frame))
        except (KeyError, TypeError, ValueError):
            continue
    a = np.array(sorted(rows), dtype=np.float64).reshape(-1, 4)
    return TruthTrack(a[:, 0], a[:, 1], a[:, 2], a[:, 3], tuple(contacts))
