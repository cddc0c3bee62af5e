"""Stage footprint: the robot's outline on the floor, read off the trained field.

`trainer.footprint.evaluate` (numpy and shapely only) compares a footprint and camera pose
with a simulated truth, for `nerfoot eval footprint`.
"""
