"""The vehicle daemon's foundations: systemd integration, its config file, its persisted mission state.

What ``rasauv daemon`` (run by ``deploy/systemd/rasauv@.service``) builds on:

- :mod:`autonomy.daemon.systemd`: ``sd_notify`` (READY, STATUS, STOPPING)
  and the watchdog pinged from the control loop's own tick;
- :mod:`autonomy.daemon.config`: ``/etc/rasauv/vehicle-<id>.toml``, its
  links, rates, failsafe limits and directories;
- :mod:`autonomy.daemon.state`: the mission snapshot written atomically
  to the state directory, so a restarted daemon can resume.

and the daemon itself (imported where used: they pull in the whole loop):

- :mod:`autonomy.daemon.run`: ``rasauv daemon``, the loop on the real clock
  with the real wires, start, stop, failsafes;
- :mod:`autonomy.daemon.check`: ``rasauv daemon --check``;
- :mod:`autonomy.daemon.mission`: the mission file against the config, an
  uploaded path kept over restarts;
- :mod:`autonomy.daemon.resume`: a loop's snapshot, and a loop rebuilt from one.

The loop itself is :class:`autonomy.vehicle.VehicleLoop`; the daemon only
gives it a real clock and real transports.
"""

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from autonomy.daemon.config import DaemonConfig, FailsafeConfig, RatesConfig, load_daemon_config
    from autonomy.daemon.state import MissionSnapshot, load_snapshot, save_snapshot
    from autonomy.daemon.systemd import SystemdNotifier, Watchdog, ping_due, watchdog_from_environ

__all__ = [
    "DaemonConfig",
    "FailsafeConfig",
    "MissionSnapshot",
    "RatesConfig",
    "SystemdNotifier",
    "Watchdog",
    "load_daemon_config",
    "load_snapshot",
    "ping_due",
    "save_snapshot",
    "watchdog_from_environ",
]

_MODULE_OF = {
    **dict.fromkeys(("DaemonConfig", "FailsafeConfig", "RatesConfig", "load_daemon_config"), "config"),
    **dict.fromkeys(("MissionSnapshot", "load_snapshot", "save_snapshot"), "state"),
    **dict.fromkeys(("SystemdNotifier", "Watchdog", "ping_due", "watchdog_from_environ"), "systemd"),
}


def __getattr__(name: str) -> Any:
    """The names above, imported when first asked for: ``autonomy.daemon.systemd`` alone (the emulator's and the
    channel's sd_notify) must not load the config, which pulls in the whole vehicle loop."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)
