"""LABMATE platform dynamics (Yun and Sarkar, sections 2.1-2.2): the plant, pure numpy (no ROS)."""

from dpf_sim.contact import ContactLoads, contact_loads
from dpf_sim.integrate import BatchPlant, Plant
from dpf_sim.noise import Measurement, MeasurementNoise, NoiseOptions
from dpf_sim.params import PlantOptions, RobotParams

__all__ = [
    'BatchPlant',
    'ContactLoads',
    'Measurement',
    'MeasurementNoise',
    'NoiseOptions',
    'Plant',
    'PlantOptions',
    'RobotParams',
    'contact_loads',
]
