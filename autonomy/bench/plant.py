"""The benchmarks' plant: the simulator's emulated board, on a wire with no codec.

``rasauv sim`` puts each :class:`~vehicle_model.board.EmulatedBoard` behind
a MAVLink wire, as on the vehicle.  The benchmarks that fly one vehicle
(``bench control``, ``bench ekf``) use the same board, and the vehicle loop's
own stages (:mod:`autonomy.vehicle.stages`) on its autonomy side, but hand
the records across as they are: a MAVLink wire would round every frame to
float32 and put its decode time into the figures, and these benchmarks
measure the controllers and the estimator (``bench wires`` measures the
wires).

Per control tick: :meth:`Plant.step` (the board takes what was sent, advances
the emulator, publishes), :meth:`DirectWire.poll` (the frames), then the
autonomy's command through :meth:`DirectWire.send`, which the board takes
at the next step, before advancing: the command acts from the tick that
computed it, as the benchmarks' hand-written loops had it.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from bridge.records import BoardInput, SensorFrame
from vehicle_model import EmulatedVehicle
from vehicle_model.board import EmulatedBoard

__all__ = ["DirectWire", "Plant", "emulated_plant"]


class DirectWire:
    """Both sides of a codec-free wire: the autonomy's (:class:`~bridge.board.BoardWire`) and the board's.

    The board side is :attr:`board_side` (a :class:`~bridge.board.BoardSideWire`).
    """

    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()
        self._to_board: list[BoardInput] = []
        self._to_autonomy: list[SensorFrame] = []
        self.board_side = _BoardSide(self)

    # the autonomy's side
    def poll(self) -> list[SensorFrame]:
        frames, self._to_autonomy = self._to_autonomy, []
        self.counters["rx.frames"] += len(frames)
        return frames

    def send(self, message: BoardInput) -> None:
        self.counters[f"tx.{type(message).__name__}"] += 1
        self._to_board.append(message)

    def close(self) -> None:
        pass


class _BoardSide:
    def __init__(self, wire: DirectWire) -> None:
        self._wire = wire
        self.counters: Counter[str] = Counter()

    def poll(self) -> list[BoardInput]:
        inputs, self._wire._to_board = self._wire._to_board, []
        return inputs

    def publish(self, frames: Sequence[SensorFrame]) -> None:
        self._wire._to_autonomy.extend(frames)

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class Plant:
    """One emulated vehicle behind its board, and the autonomy's end of the wire to it."""

    emulator: EmulatedVehicle
    board: EmulatedBoard
    wire: DirectWire

    def step(self, t_s: float) -> list[SensorFrame]:
        """Advance the board to ``t_s`` (s) and hand the autonomy the frames it published."""
        self.board.step(t_s)
        return self.wire.poll()


def emulated_plant(emulator: EmulatedVehicle) -> Plant:
    """``emulator`` behind an :class:`EmulatedBoard` (its 1 s command timeout included) on a :class:`DirectWire`."""
    wire = DirectWire()
    return Plant(emulator, EmulatedBoard(emulator, [wire.board_side]), wire)
