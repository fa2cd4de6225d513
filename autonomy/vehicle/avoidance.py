"""The vehicle loop's obstacle side: the map, what the fleet is told, the mission events, the detour.

DESIGN 5.7 in the loop's terms:

- every range ping goes into the map with the estimate of its time, as a
  look along its beam (free space: what the map holds and the beam looked
  straight through goes), and a rock's return also as a point;
  neighbours' OBSTACLE messages are merged in as sightings, and this
  vehicle shares its own: each obstacle when first characterised, again at
  once when its circle moved or changed radius by more than
  ``reshare_change_m`` (either way: a first look's circle is often too big,
  and a neighbour must not keep it) or its confidence rose by
  ``reshare_confidence``, and otherwise at most every ``share_every_s``;
  a wall or non-convex rock is shared as its parts (map.py), one OBSTACLE
  per part, but one at a time: a part goes only when no other OBSTACLE
  waits for the link (beside a NAV a frame holds one OBSTACLE when
  authenticated, two when not; more displace the NAV, which the queue ranks
  last), new and changed parts first, then the stalest every
  ``share_every_s``;
- in A, an obstacle not yet decided on that lies ahead of the formation and
  within reach of it raises OBSTACLE_IN_RANGE;
- in B, the passages ahead are classified (the paper's criterion,
  :func:`autonomy.obstacles.passages_along`) into PASSAGE_WIDE, _THIN or
  _BLOCKED at every change of the map; after ``characterise_s`` of sweeping
  in the transversal line the decision is the latest class the map has held
  for ``settle_s`` on end, not one it took a moment ago (a neighbour's
  OBSTACLE with a circle drawn too big put the paper's thin passage, 6 m
  free beyond 2 d_s, at -2.3 m from 0.8 s before a real-clock fleet's
  decision to 13 s after: its coordinator and one more vehicle judged it
  blocked, the third thin, and the fleet split).  Not the class held longest
  over the whole time: early in B the map has not yet seen both sides of a
  gap ("no passage": wide), and a vehicle that weighed that flew on in the
  triangle while the others formed the line (paper-fig6, 3 seeds in 10);
  the obstacles seen are then decided on;
- in C, PASSAGE_CLEARED once the virtual point is ``clear_margin_m`` past the
  thin passage's gate plus the formation's length;
- on the path (A, B, C) the whole formation shifts across it round what
  the map holds (:mod:`autonomy.obstacles.corridor`), recomputed when the
  map or the pattern's width changes;
- in every mode, while an obstacle still blocks the vehicle's own leg, the
  controller gets the detour field round what blocks it
  (:mod:`autonomy.obstacles.detour`), rebuilt when what blocks it changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from autonomy.control.path import Path
from autonomy.control.types import LegReference
from autonomy.lookup.obstacle_field import TravelTimeField
from autonomy.mission import MissionEvent
from autonomy.obstacles import ObstacleMap, ObstacleMapConfig, ObstacleSighting, passages_along
from autonomy.obstacles.corridor import LateralShift, lateral_shift
from autonomy.obstacles.detour import blocking_obstacles, detour_field
from autonomy.obstacles.passage import Passage, PassageWidth
from autonomy.records import CircleObstacle, Estimate
from bridge.acoustic.messages import ObstacleMessage
from bridge.records import MissionMode, RangeFrame

__all__ = ["Avoidance", "AvoidanceConfig", "classify_passages", "describe_passages", "settled_class"]


def describe_passages(passages: tuple[Passage, ...], ahead_m: float) -> str:
    """The passages a decision saw, for an operator: each pair's class, free width and distance ahead."""
    if not passages:
        return f"no passage within {ahead_m:.0f} m ahead"
    return "; ".join(
        f"obstacles {p.first}-{p.second} {p.width.value}: {p.geometry.criterion_m:.1f} m free beyond 2 d_s, "
        f"gate {p.geometry.along_m:.0f} m ahead"
        for p in passages
    )


def classify_passages(passages: tuple[Passage, ...]) -> MissionEvent:
    """THIN if one passage ahead is thin (the longitudinal line goes through it), BLOCKED if every one is,
    else WIDE (none, or all wide: the formation goes on)."""
    if any(p.width is PassageWidth.THIN for p in passages):
        return MissionEvent.PASSAGE_THIN
    if passages and all(p.width is PassageWidth.BLOCKED for p in passages):
        return MissionEvent.PASSAGE_BLOCKED
    return MissionEvent.PASSAGE_WIDE


def settled_class(
    held: list[tuple[float, MissionEvent, tuple[Passage, ...]]], t_s: float, settle_s: float
) -> tuple[MissionEvent, tuple[Passage, ...], float] | None:
    """The latest class held ``settle_s`` or more on end (runs of one class merged; the latest run if none
    is that long), the passages last seen with it, and how long it held (s); None: nothing held.

    ``held``: (since, class, passages) at each change of the map, in time order; the last holds to ``t_s``.
    """
    runs: list[list[Any]] = []  # [since, until, class, passages]
    for i, (since, event, passages) in enumerate(held):
        until = held[i + 1][0] if i + 1 < len(held) else t_s
        if runs and runs[-1][2] is event:
            runs[-1][1], runs[-1][3] = until, passages
        else:
            runs.append([since, until, event, passages])
    if not runs:
        return None
    chosen = next((r for r in reversed(runs) if r[1] - r[0] >= settle_s), runs[-1])
    return chosen[2], chosen[3], chosen[1] - chosen[0]


@dataclass(frozen=True)
class AvoidanceConfig:
    """Distances in metres, times in seconds."""

    safety_m: float
    """d_s, the scenario's safety distance."""
    range_m: float = 60.0
    """How far ahead of the virtual point an obstacle is "in range" (the range finder's reach)."""
    lateral_reach_m: float = 20.0
    """Beyond the pattern's half width, how far to the side an obstacle still concerns the formation."""
    characterise_s: float = 20.0
    settle_s: float = 3.0
    """A class the map has shown for less than this at the decision is passed over for the one before it."""
    vehicle_margin_m: float = 2.0
    clear_margin_m: float = 15.0
    share_every_s: float = 60.0
    reshare_change_m: float = 1.0
    reshare_confidence: float = 0.2
    lookahead_m: float = 40.0
    """The leg ahead within which an obstacle blocks it (the controller's leg_clear_lookahead_m)."""
    field_every_s: float = 5.0
    """The detour field is rebuilt at most this often (fast marching is 50 ms)."""


class Avoidance:
    """One vehicle's obstacle map and the decisions the mission takes on it."""

    def __init__(self, vehicle_id: int, config: AvoidanceConfig) -> None:
        self.id = vehicle_id
        self.config = config
        self.map = ObstacleMap(ObstacleMapConfig(safety_m=config.safety_m))
        self._decided: set[int] = set()
        self.decision_reason = ""
        """What the last passage decision saw: each passage ahead, its class and free width (for the log)."""
        self._shared: dict[int, ObstacleSighting] = {}  # own obstacle id (mod 64) -> what was last sent
        self._parts_sent: dict[int, ObstacleSighting] = {}  # a part's id (mod 64) -> what was last sent
        self._parts_due: dict[int, ObstacleSighting] = {}  # parts new or changed, not yet sent, oldest first
        self._characterising_since: float | None = None
        self._thin: Passage | None = None
        self._passed: list[tuple[float, float]] = []  # gates of thin passages flown, held by the shift
        self._probe: Passage | None = None  # in B: the thin passage the map so far shows ahead
        self._probe_version = -1
        self._held: list[tuple[float, MissionEvent, tuple[Passage, ...]]] = []
        """In B: (since when, the class, its passages) at each change of the map: what the decision weighs."""
        self._field: TravelTimeField | None = None
        self._field_key: tuple[tuple[float, float, float], ...] = ()
        self._field_t = -math.inf
        self._shift: LateralShift | None = None
        self._shift_key: tuple[int, float, tuple[float, float] | None, int] | None = None

    # ------------------------------------------------------------ inputs

    def ping(self, frame: RangeFrame, estimate: Estimate) -> None:
        self.map.add_ping(frame, estimate)

    def look(self, frame: RangeFrame, estimate: Estimate) -> None:
        self.map.add_look(frame, estimate)

    def heard(self, message: ObstacleMessage, source_id: int, t_s: float) -> None:
        self.map.add_sighting(
            ObstacleSighting(
                t_s,
                source_id,
                (message.centre_x_m, message.centre_y_m),
                message.radius_m,
                message.confidence,
                obstacle_id=message.obstacle_id,
            )
        )

    def tick(self, t_s: float, obstacle_waiting: bool = False) -> list[ObstacleMessage]:
        """Fold this tick's pings into the map; the OBSTACLE messages to send.

        ``obstacle_waiting``: an OBSTACLE is still queued for the link (the
        modem's queue); then no part is added to it.
        """
        self.map.tick(t_s)
        out = []
        cfg = self.config
        for s in self.map.sightings_to_share(self.id, t_s):
            last = self._shared.get(s.obstacle_id)
            if last is None or t_s - last.t_s >= cfg.share_every_s or _changed(last, s, cfg):
                self._shared[s.obstacle_id] = s
                out.append(_message(s))
        for s in self.map.parts_to_share(self.id, t_s):
            last = self._parts_sent.get(s.obstacle_id)
            if last is None or _changed(last, s, cfg):
                self._parts_due.pop(s.obstacle_id, None)
                self._parts_due[s.obstacle_id] = s
        part = None if out or obstacle_waiting else self._next_part(t_s)
        if part is not None:
            self._parts_sent[part.obstacle_id] = part
            out.append(_message(part))
        return out

    def _next_part(self, t_s: float) -> ObstacleSighting | None:
        """The part to send now: the oldest due, else the stalest sent ``share_every_s`` ago or more."""
        if self._parts_due:
            wire_id = next(iter(self._parts_due))
            s = self._parts_due.pop(wire_id)
            return ObstacleSighting(t_s, s.sender_id, s.center_ne_m, s.radius_m, s.confidence, s.obstacle_id)
        stalest = min(self._parts_sent.values(), key=lambda s: s.t_s, default=None)
        if stalest is None or t_s - stalest.t_s < self.config.share_every_s:
            return None
        return ObstacleSighting(
            t_s, stalest.sender_id, stalest.center_ne_m, stalest.radius_m, stalest.confidence, stalest.obstacle_id
        )

    @property
    def obstacles(self) -> tuple[CircleObstacle, ...]:
        return self.map.obstacles()

    # ------------------------------------------------------------ mission events

    def events(
        self,
        mode: MissionMode,
        t_s: float,
        point_ne_m: tuple[float, float],
        heading_rad: float,
        half_width_m: float,
        mission_width_m: float,
        length_m: float,
    ) -> list[MissionEvent]:
        """The obstacle events of this tick, seen from the formation's virtual point and path heading."""
        cfg = self.config
        if mode is not MissionMode.B:
            self._characterising_since = None
            self._probe, self._probe_version = None, -1
            self._held = []
        if mode is MissionMode.A and self._undecided_ahead(point_ne_m, heading_rad, half_width_m):
            return [MissionEvent.OBSTACLE_IN_RANGE]
        if mode is MissionMode.B:
            if self._characterising_since is None:
                self._characterising_since = t_s
            if self.map.version != self._probe_version:
                self._probe_version = self.map.version
                passages = self._passages(point_ne_m, heading_rad, mission_width_m)
                self._probe = self._thin_ahead(passages)
                self._held.append((t_s, classify_passages(passages), passages))
            if t_s - self._characterising_since >= cfg.characterise_s:
                return [self._decide(t_s)]
        if mode is MissionMode.C and self._thin is not None:
            gate = self._thin.geometry.gate_mid_ne_m
            past = (point_ne_m[0] - gate[0]) * math.cos(heading_rad) + (point_ne_m[1] - gate[1]) * math.sin(heading_rad)
            if past >= length_m + cfg.clear_margin_m:
                self._passed.append(gate)
                self._thin = None
                return [MissionEvent.PASSAGE_CLEARED]
        return []

    def _undecided_ahead(self, point_ne_m: tuple[float, float], heading_rad: float, half_width_m: float) -> bool:
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        for record in self.map.records():
            if record.obstacle_id in self._decided:
                continue
            for circle in record.keep_clear_circles:
                dn, de = circle.center_ne_m[0] - point_ne_m[0], circle.center_ne_m[1] - point_ne_m[1]
                along, cross = dn * c + de * s, -dn * s + de * c
                reach = circle.radius_m + self.config.safety_m
                if -reach < along < self.config.range_m + reach and abs(cross) - reach < half_width_m + (
                    self.config.lateral_reach_m
                ):
                    return True
        return False

    @property
    def _passage_reach_m(self) -> float:
        """How far ahead of the virtual point passages are looked for: twice the range finder's range."""
        return self.config.range_m * 2.0

    def _passages(
        self, point_ne_m: tuple[float, float], heading_rad: float, mission_width_m: float
    ) -> tuple[Passage, ...]:
        cfg = self.config
        ahead = self._passage_reach_m
        end = (point_ne_m[0] + ahead * math.cos(heading_rad), point_ne_m[1] + ahead * math.sin(heading_rad))
        return passages_along(
            point_ne_m,
            end,
            self.obstacles,
            pattern_width_m=mission_width_m,
            vehicle_margin_m=cfg.vehicle_margin_m,
            reach_m=cfg.lateral_reach_m,
        )

    @staticmethod
    def _thin_ahead(passages: tuple[Passage, ...]) -> Passage | None:
        return next((p for p in passages if p.width is PassageWidth.THIN), None)

    def _decide(self, t_s: float) -> MissionEvent:
        """The latest class the map held for settle_s on end, on the passages it showed last with it."""
        held = settled_class(self._held, t_s, self.config.settle_s)
        decision, passages, for_s = held if held is not None else (MissionEvent.PASSAGE_WIDE, (), 0.0)
        self._decided.update(r.obstacle_id for r in self.map.records())
        window = t_s - (self._characterising_since if self._characterising_since is not None else t_s)
        reason = describe_passages(passages, self._passage_reach_m)
        self.decision_reason = f"{reason} (the map's class for {for_s:.0f} s of {window:.0f} on end)"
        if decision is MissionEvent.PASSAGE_THIN:
            self._thin = self._thin_ahead(passages)
        return decision

    # ------------------------------------------------------------ the formation's way round

    def shift(self, path: Path, half_width_m: float) -> LateralShift | None:
        """The formation's lateral shift round the map's obstacles for a pattern of this half width (cached).

        While a thin passage is being passed (C) the shift holds its gate, as the decision took it.
        While one is being characterised (B), the shift aims at the thin passage the map shows so far:
        sized for the transversal line on a map still growing, the nearest free line jumped from the
        gap to round the far side of O3 and back (50 m across, on paper-fig6), and the vehicles
        following it crossed one another's tracks just before the decision took them through the gap.
        """
        passage = self._thin if self._thin is not None else self._probe
        gate = None if passage is None else passage.geometry.gate_mid_ne_m
        key = (self.map.version, round(2.0 * half_width_m) / 2.0, gate, len(self._passed))
        if key != self._shift_key:
            self._shift_key = key
            self._shift = lateral_shift(
                path,
                self.obstacles,
                key[1],
                margin_m=self.config.vehicle_margin_m,
                gate_ne_m=gate,
                passed_gates_ne_m=self._passed,
            )
        return self._shift

    def _passage_sides(self) -> set[int]:
        """Indices into :attr:`obstacles` of the sides of the thin passage being flown (C), if any."""
        if self._thin is None:
            return set()
        gate = self._thin.geometry.gate_mid_ne_m
        width = self._thin.geometry.criterion_m + 2.0 * self.config.safety_m
        return {
            i
            for i, o in enumerate(self.obstacles)
            if math.dist(o.center_ne_m, gate) - o.radius_m < width + self.config.vehicle_margin_m
        }

    # ------------------------------------------------------------ the detour

    def field(self, estimate: Estimate, leg: LegReference, t_s: float) -> TravelTimeField | None:
        """The detour field while an obstacle blocks this vehicle's leg ahead; None while the leg is clear.

        Not round the sides of a thin passage the fleet is flying (C): the slots go through its gate,
        and the field, on a 1 m grid with d_s round each rock, read a 3 m gap closed and took the
        last vehicle of the line round the far side of O3 (0.2 m from it, on paper-fig6).  The
        controller's own obstacle constraints keep it off the sides.
        """
        sides = self._passage_sides()
        candidates = tuple(o for i, o in enumerate(self.obstacles) if i not in sides)
        blockers = blocking_obstacles(estimate, leg, candidates, self.config.lookahead_m)
        if not blockers:
            return None
        key = tuple(sorted((round(o.center_ne_m[0]), round(o.center_ne_m[1]), round(o.radius_m)) for o in blockers))
        stale = key != self._field_key and t_s - self._field_t >= self.config.field_every_s
        if self._field is None or stale:
            # Every obstacle near the blockers takes part, so the detour round one does not run into the next,
            # and all of it: of a wall's parts only those near, the field would lead round them into the rest.
            close = [
                any(
                    math.dist(o.center_ne_m, b.center_ne_m) < o.radius_m + b.radius_m + 4 * self.config.safety_m + 30.0
                    for b in blockers
                )
                for o in self.obstacles
            ]
            ids = {o.obstacle_id for o, c in zip(self.obstacles, close, strict=True) if c} - {None}
            near = tuple(o for o, c in zip(self.obstacles, close, strict=True) if c or o.obstacle_id in ids)
            self._field = detour_field(leg, near)
            self._field_key, self._field_t = key, t_s
        return self._field


def _message(s: ObstacleSighting) -> ObstacleMessage:
    return ObstacleMessage(
        s.center_ne_m[0], s.center_ne_m[1], min(s.radius_m, 500.0), min(s.confidence, 1.0), obstacle_id=s.obstacle_id
    )


def _changed(last: ObstacleSighting, now: ObstacleSighting, config: AvoidanceConfig) -> bool:
    """Whether a neighbour holding ``last`` would be misled enough to be told ``now`` before the schedule."""
    moved = math.dist(last.center_ne_m, now.center_ne_m)
    resized = abs(now.radius_m - last.radius_m)
    return (
        moved > config.reshare_change_m
        or resized > config.reshare_change_m
        or now.confidence > last.confidence + config.reshare_confidence
    )
