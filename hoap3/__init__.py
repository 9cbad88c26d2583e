"""The Fujitsu HOAP-3 humanoid: its numbers (``robot.toml``), readers of its files, identification of
its pendulum and the controller that embeds the generated C.  Work in progress: see the issues."""
from .robot import Robot, load_robot

__all__ = ["Robot", "load_robot"]
