"""The simulated room as a site driven by the real gateway: the pybullet world's cameras
feed the edge daemon, the daemon's commands reach the robots' `drivers.Receiver`s over
zenoh on 127.0.0.1, and the receivers' setpoints move the robots through `SimSite`, where
their true geometry is judged. Used by `nerfoot experiment reach` (closed loop),
`nerfoot soak` and `make demo`. Needs the sim extra (pybullet)."""
