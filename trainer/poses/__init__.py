"""Stage poses: `T_cam_robot` per frame, in SPEC's robot frame and metric scale.

The robot spins in place in front of a static camera, so in the robot frame the camera
moves on a circle around a vertical axis at constant height (the spin model,
`trainer.poses.spin`). The model is fitted to structure from motion on the masked robot
(`sfm`, `circle`), or, when SfM cannot register enough frames, estimated from the
silhouettes alone (`fallback`); the floor, scale and forward direction come from the
capture (`anchor`), the silhouettes refine it jointly (`refine`), then the frames' colours
through a short field training (`photometric`).
"""
