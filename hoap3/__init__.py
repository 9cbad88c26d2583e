"""The Fujitsu HOAP-3 humanoid: its numbers (``robot.toml``, ``fsr.toml``), readers and writers of its
files (``hoap3.files``), foot-sensor ZMP (``hoap3.fsr``), identification of its pendulum
(``hoap3.identify``), sequence export (``hoap3.export``), the C controller (``hoap3/controller``, bound
by ``hoap3.controller``) and software in the loop (``hoap3.sil``)."""
from .robot import Robot, load_robot

__all__ = ["Robot", "load_robot"]
