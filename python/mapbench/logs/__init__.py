"""Sensor logs: the in-memory :class:`SensorLog`, CARMEN text logs and ROS bags."""

from mapbench.logs.carmen import read_carmen, write_carmen
from mapbench.logs.formats import FORMATS, Finding, findings, read_log
from mapbench.logs.real import UDACITY_SONAR, read_radish, read_udacity_sonar
from mapbench.logs.rosbag import read_rosbag
from mapbench.logs.sensorlog import PIONEER_3DX, ReadingKind, SensorLog, SensorRig, Transducer

__all__ = [
    "FORMATS",
    "PIONEER_3DX",
    "UDACITY_SONAR",
    "Finding",
    "ReadingKind",
    "SensorLog",
    "SensorRig",
    "Transducer",
    "findings",
    "read_carmen",
    "read_log",
    "read_radish",
    "read_rosbag",
    "read_udacity_sonar",
    "write_carmen",
]
