"""pybullet, imported once with its build-time banner (printed on stderr) kept in the log.

The simulator's modules take pybullet from here (`from nerfoot.sim.bullet import p`).
"""

from nerfoot.sim.quiet import c_output_to_log

with c_output_to_log(2):
    import pybullet as p

__all__ = ["p"]
