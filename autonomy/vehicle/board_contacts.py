"""The board's contact reports as the autonomy takes them: a new contact, or the one still on.

The board reports a contact when it begins and again every
:data:`~bridge.records.CONTACT_REPEAT_S` while it lasts (a single report is
lost when nobody listens yet).  A report of something heard touched within
``1.5 * CONTACT_REPEAT_S`` is the same contact; anything else is a new one,
which the vehicle logs and the daemon tells the ground station.
"""

from __future__ import annotations

from bridge.records import CONTACT_REPEAT_S, ContactFrame

__all__ = ["SAME_CONTACT_S", "ContactReports"]

SAME_CONTACT_S = 1.5 * CONTACT_REPEAT_S
"""A report this soon after the last of the same thing is the same contact, still on (s)."""


class ContactReports:
    """Every contact the board reported, once each (``contacts``), on the receiver's clock."""

    def __init__(self) -> None:
        self.contacts: list[ContactFrame] = []
        self._last_heard_s: dict[int | None, float] = {}

    def take(self, frame: ContactFrame) -> bool:
        """Note a report; True when it is a new contact (then also in ``contacts``)."""
        key = frame.other_vehicle_id
        last = self._last_heard_s.get(key)
        self._last_heard_s[key] = frame.t_s
        if last is not None and 0.0 <= frame.t_s - last <= SAME_CONTACT_S:
            return False
        self.contacts.append(frame)
        return True
