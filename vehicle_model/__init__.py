"""The plant: REMUS 100 dynamics, actuators, currents, obstacles, sensors, the emulator.

Nothing here knows of the autonomy.  The physics (:mod:`dynamics`,
:mod:`integrate`), the world and the sensors import nothing else of ours; only
the emulator will speak the vehicle board's wires through ``bridge``.

Sign convention: a positive rudder angle turns the vehicle to starboard (yaw
rate r > 0, heading increases).  Local frame NED, heading clockwise from north.
"""

from vehicle_model.angles import angle_residual, wrap_pi
from vehicle_model.current import CurrentField
from vehicle_model.dynamics import saturate_command, state_derivative, thrust_n
from vehicle_model.emulator import EmulatedVehicle, EmulatorConfig
from vehicle_model.errors import ConfigError, RasauvError
from vehicle_model.frames import (
    ActuatorFrame,
    AhrsFrame,
    DepthState,
    DepthStateFrame,
    DvlFrame,
    GpsFrame,
    RangeFrame,
    SensorFrame,
)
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
from vehicle_model.state import ActuatorCommand, VehicleState
from vehicle_model.trim import straight_run_rpm, trim_thrust_n
from vehicle_model.world import Circle, Obstacle, Polygon, World

__all__ = [
    "DEFAULT_VEHICLE_FILE",
    "ActuatorCommand",
    "ActuatorFrame",
    "AhrsConfig",
    "AhrsFrame",
    "Circle",
    "ConfigError",
    "CurrentField",
    "DepthState",
    "DepthStateFrame",
    "DvlConfig",
    "DvlFrame",
    "EmulatedVehicle",
    "EmulatorConfig",
    "FaultKind",
    "GpsConfig",
    "GpsFrame",
    "ModelCoefficients",
    "Obstacle",
    "Polygon",
    "RangeFinderConfig",
    "RangeFrame",
    "RasauvError",
    "SensorFault",
    "SensorFrame",
    "SpeedStep",
    "SteadyStateError",
    "SteadyTurn",
    "Trajectory",
    "VehicleParams",
    "VehicleState",
    "World",
    "angle_residual",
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
    "wrap_pi",
]
