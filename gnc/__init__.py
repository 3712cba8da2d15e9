"""GNC: relative trajectory, attitude dynamics, dust impacts, sensors, navigation filter,
guidance and control for the comet fly-by loop (DESIGN.md §7).

Every module is shaped like a Basilisk module: frozen dataclass messages in and out,
``reset(t_ns)`` and ``update(t_ns, ...)`` on integer-nanosecond loop time, the maths in
pure numpy functions. ``gnc`` imports neither ``renderer`` nor ``harness``.
"""

from gnc.attitude import AttitudeMekf
from gnc.centroid_error import CentroidErrorModel
from gnc.control import (
    Mode,
    ModeStatus,
    MPCController,
    PDController,
    PointingModeManager,
    tracking_authority_required,
)
from gnc.dust import (
    DustImpact,
    DustImpactGenerator,
    DustImpactParams,
    GrainBin,
    ShieldPanel,
    flyby_fluence,
    scripted_kick,
)
from gnc.dynamics import (
    TIGHT,
    AngularImpulse,
    AttitudeDynamics,
    AttitudeState,
    IntegratorSettings,
    SpacecraftParams,
    WheelTorqueCmd,
)
from gnc.filter import LosMeasurement, NavEstimate, NavFilter
from gnc.frames import FRAME_LEGEND
from gnc.guidance import AttitudeReference, PointingGuidance
from gnc.sensors import Gyro, GyroParams, LosSensor, StarTracker, los_measurement_from_centroid
from gnc.trajectory import StraightLineFlyby, TrajectoryError, hermite_interpolate

__all__ = [
    "FRAME_LEGEND",
    "TIGHT",
    "AngularImpulse",
    "AttitudeDynamics",
    "AttitudeMekf",
    "AttitudeReference",
    "AttitudeState",
    "CentroidErrorModel",
    "DustImpact",
    "DustImpactGenerator",
    "DustImpactParams",
    "GrainBin",
    "Gyro",
    "GyroParams",
    "IntegratorSettings",
    "LosMeasurement",
    "LosSensor",
    "MPCController",
    "Mode",
    "ModeStatus",
    "NavEstimate",
    "NavFilter",
    "PDController",
    "PointingGuidance",
    "PointingModeManager",
    "ShieldPanel",
    "SpacecraftParams",
    "StarTracker",
    "StraightLineFlyby",
    "TrajectoryError",
    "WheelTorqueCmd",
    "flyby_fluence",
    "hermite_interpolate",
    "los_measurement_from_centroid",
    "scripted_kick",
    "tracking_authority_required",
]
