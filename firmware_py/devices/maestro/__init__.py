"""Pololu Maestro (Mini Maestro 12): the joint bus."""
from .channels import HS5585MH_US_PER_RAD, JointCalibration
from .joint_bus import MaestroJointBus

__all__ = ["HS5585MH_US_PER_RAD", "JointCalibration", "MaestroJointBus"]
