"""The simulated world: a pybullet room with CCTV cameras and robots from URDF.

`world.SimWorld` is the live world (gateway `sim` camera source, soak tests);
`capture.generate_capture` and `evalset.generate_evalset` write the SPEC's calibration
captures and evaluation sets with ground truth. See docs/simulation.md for the frames.
Importing this package does not import pybullet; its modules do.
"""
