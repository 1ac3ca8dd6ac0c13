"""Sensor logs: the in-memory :class:`SensorLog`, CARMEN text logs and ROS bags."""

from mapbench.logs.sensorlog import PIONEER_3DX, ReadingKind, SensorLog, SensorRig, Transducer

__all__ = ["PIONEER_3DX", "ReadingKind", "SensorLog", "SensorRig", "Transducer"]
