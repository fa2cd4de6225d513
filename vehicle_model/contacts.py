"""What counts as a contact, and the board's watch for one: the emulation layer's ground truth.

Part of the emulation layer (DESIGN section 3).  One definition serves the
emulated board, which reports each contact on its wire as it happens (the
lockstep simulator's boards and the real-time ``rasauv emulate`` alike), and
the simulator's scorer, which counts what the boards reported:

- **an obstacle**: the vehicle's centre on or inside an obstacle's surface,
  clearance ``<= 0`` (:meth:`vehicle_model.world.World.clearance_m`);
- **a vehicle**: another vehicle's centre nearer than :data:`CONTACT_M`, both
  in one water column (depths less than :data:`VERTICAL_CLEAR_M` apart: the
  hulls :mod:`vehicle_model.hulls` gives the range finder).

A contact is reported when it begins (and the board repeats the report while
it lasts, :data:`~bridge.records.CONTACT_REPEAT_S`); it has ended when the vehicle is
clear again (clearance > 0, or :data:`CONTACT_M` or more apart), and a new
one may then begin.  The board looks after every 50 ms physics step, except
while the distances it last measured say no contact can begin yet
(:func:`quiet_for_s`, never longer than :data:`MAX_QUIET_S`), so a touch is
caught however short it is.
"""

from __future__ import annotations

from collections.abc import Iterable

from bridge.records import ContactFrame

__all__ = ["CONTACT_M", "MAX_GROUND_SPEED_MPS", "MAX_QUIET_S", "VERTICAL_CLEAR_M", "ContactWatch", "quiet_for_s"]

CONTACT_M = 1.0
"""Two vehicles at the same depth closer than this (a REMUS 100 is 1.6 m long, 0.19 m across) collide."""
VERTICAL_CLEAR_M = 1.5
"""Two vehicles this far apart in depth pass one above the other: the hull's 0.19 m and each one's depth
keeping (+-0.5 m), with room.  A vehicle rising to the surface is at its depth for the first of it."""


MAX_GROUND_SPEED_MPS = 5.0
"""No vehicle moves faster over ground (a REMUS 100 tops out at 2.6 m/s, the currents we fly are < 1 m/s)."""


MAX_QUIET_S = 0.5
"""The longest the watch looks away: a vehicle that enters this one's water column (diving, or heard
again in real time) was not among the distances it bounded."""


def quiet_for_s(obstacle_clearance_m: float, nearest_vehicle_m: float) -> float:
    """How long (s, at most MAX_QUIET_S) no contact can begin: a clearance closes no faster than the
    vehicle moves, and two vehicles close no faster than both do (distances are 1-Lipschitz in the
    positions).  0 while touching or when a distance is not a number: the watch looks at the next step."""
    rock = obstacle_clearance_m / MAX_GROUND_SPEED_MPS
    hull = (nearest_vehicle_m - CONTACT_M) / (2.0 * MAX_GROUND_SPEED_MPS)
    quiet = min(rock, hull, MAX_QUIET_S)
    return quiet if quiet > 0.0 else 0.0


class ContactWatch:
    """Edge detection of contacts for one vehicle: a :class:`ContactFrame` when one begins, none while it lasts.

    ``touching`` holds what the vehicle is in contact with now, and how far in
    (m): None for the obstacles (one contact, whichever rock), a vehicle id for
    a hull.
    """

    def __init__(self) -> None:
        self.touching: dict[int | None, float] = {}

    def update(
        self, t_s: float, obstacle_clearance_m: float, neighbour_distances_m: Iterable[tuple[int, float]]
    ) -> list[ContactFrame]:
        """The contacts that begin at ``t_s``.

        ``obstacle_clearance_m``: the centre's clearance from the nearest
        obstacle surface (m; inf with none); ``neighbour_distances_m``:
        (vehicle id, centre distance m) of each vehicle in this one's water
        column.  A distance that is not a number counts as no contact.
        """
        now: dict[int | None, float] = {}
        if obstacle_clearance_m <= 0.0:
            now[None] = max(0.0, -obstacle_clearance_m)  # on the surface: 0, not -0
        for vid, d in neighbour_distances_m:
            if d < CONTACT_M:  # NaN compares false: not a contact
                now[vid] = CONTACT_M - d
        began = [ContactFrame(t_s, key, depth) for key, depth in now.items() if key not in self.touching]
        self.touching = now
        return sorted(began, key=lambda f: -1 if f.other_vehicle_id is None else f.other_vehicle_id)
