"""``rasauv fleet``: a whole fleet on one machine as separate processes over real wires, as on the vehicles.

What an operator coming from MOOS-IvP's pAntler or ArduSub's SITL expects:
one command starts the acoustic channel, an emulator and a daemon per
vehicle of a scenario on loopback, says where to point a ground station,
and leaves them running; another shows how each vehicle is doing; another
stops exactly what the first started.

- :mod:`autonomy.fleet.plan`: the fleet directory, its free ports, the
  shared mission epoch and the generated configs;
- :mod:`autonomy.fleet.state`: ``fleet.json``, every process with its pid
  and command line;
- :mod:`autonomy.fleet.procs`: pids checked against ``/proc`` before any signal;
- :mod:`autonomy.fleet.notify`: systemd's side of ``sd_notify``, for READY;
- :mod:`autonomy.fleet.launch`: ``up`` and ``down``;
- :mod:`autonomy.fleet.status`: ``status``, over each daemon's ground-station link.
"""

from autonomy.fleet.launch import FleetError, RunningFleet, default_fleet_dir, start_fleet, stop_fleet
from autonomy.fleet.plan import FleetPlan, ProcessSpec, Role, VehiclePorts, plan_fleet, write_fleet
from autonomy.fleet.state import FleetState, ProcessRecord, latest_fleet_dir, load_fleet_state

__all__ = [
    "FleetError",
    "FleetPlan",
    "FleetState",
    "ProcessRecord",
    "ProcessSpec",
    "Role",
    "RunningFleet",
    "VehiclePorts",
    "default_fleet_dir",
    "latest_fleet_dir",
    "load_fleet_state",
    "plan_fleet",
    "start_fleet",
    "stop_fleet",
    "write_fleet",
]
