"""The plant: REMUS 100 dynamics, actuators, currents, obstacles, sensors, the emulator.

Nothing here knows of the autonomy.  Below it is only ``bridge``: the records
that cross the board's wire (sensor frames, actuator commands) and the
project's errors live there, and the emulator speaks the board's side of the
MAVLink and CAN wires through its codecs.

Sign convention: a positive rudder angle turns the vehicle to starboard (yaw
rate r > 0, heading increases).  Local frame NED, heading clockwise from north.
"""

from vehicle_model.current import CurrentField
from vehicle_model.dynamics import saturate_command, state_derivative, thrust_n
from vehicle_model.emulator import EmulatedVehicle, EmulatorConfig, StuckRudder
from vehicle_model.integrate import Trajectory, integrate, rk4_step
from vehicle_model.manoeuvres import SpeedStep, SteadyStateError, SteadyTurn, speed_step, steady_turn, turning_radius_m
from vehicle_model.params import (
    DEFAULT_VEHICLE_FILE,
    ModelCoefficients,
    VehicleParams,
    load_vehicle_params,
)
from vehicle_model.sensors import (
    AhrsConfig,
    DvlConfig,
    FaultKind,
    GpsConfig,
    RangeFinderConfig,
    SensorFault,
)
from vehicle_model.state import VehicleState
from vehicle_model.trim import straight_run_rpm, trim_thrust_n
from vehicle_model.world import Circle, Obstacle, Polygon, World

__all__ = [
    "DEFAULT_VEHICLE_FILE",
    "AhrsConfig",
    "Circle",
    "CurrentField",
    "DvlConfig",
    "EmulatedVehicle",
    "EmulatorConfig",
    "FaultKind",
    "GpsConfig",
    "ModelCoefficients",
    "Obstacle",
    "Polygon",
    "RangeFinderConfig",
    "SensorFault",
    "SpeedStep",
    "SteadyStateError",
    "SteadyTurn",
    "StuckRudder",
    "Trajectory",
    "VehicleParams",
    "VehicleState",
    "World",
    "integrate",
    "load_vehicle_params",
    "rk4_step",
    "saturate_command",
    "speed_step",
    "state_derivative",
    "steady_turn",
    "straight_run_rpm",
    "thrust_n",
    "trim_thrust_n",
    "turning_radius_m",
]
