"""Robot and Camera interfaces and their implementations (serial, sim, camera).

Implementations are imported from their modules (`drivers.serial`, `drivers.sim`,
`drivers.camera`) so that a deployment on hardware never imports the simulator.
"""

from drivers.base import (
    Camera,
    CameraError,
    Clock,
    Frame,
    MotionStatus,
    Robot,
    RobotDisconnected,
    RobotError,
    RobotProtocolError,
    RobotTimeout,
    ScaledClock,
    Sensing,
    Version,
    WallClock,
)

__all__ = [
    "Camera", "CameraError", "Clock", "Frame", "MotionStatus", "Robot", "RobotDisconnected",
    "RobotError", "RobotProtocolError", "RobotTimeout", "ScaledClock", "Sensing", "Version",
    "WallClock",
]
