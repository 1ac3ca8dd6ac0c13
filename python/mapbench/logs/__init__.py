"""Sensor logs: the in-memory :class:`SensorLog`, CARMEN text logs, the Radish and Udacity
logs and ROS bags (:func:`read_log` reads any of them), and maps in ROS bags
(:mod:`mapbench.logs.bagmap`). Every reader reads through :mod:`mapbench.logs.core`, whose
limits (file kinds and sizes, number ranges) hold for all of them."""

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
