"""Simulation: a robot with range sensors driving through a known world."""

from mapbench.sim.robot import OdometryNoise, drive, sample_odometry
from mapbench.sim.simulate import SURFACES, SonarModel, simulate, transducer_poses
from mapbench.sim.tour import voronoi_tour

__all__ = [
    "SURFACES",
    "OdometryNoise",
    "SonarModel",
    "drive",
    "sample_odometry",
    "simulate",
    "transducer_poses",
    "voronoi_tour",
]
