"""From a real camera to a capture: what a site needs before `nerfoot train` can run.

`lens` calibrates a camera's intrinsics (K and the 5-coefficient distortion) from a
recording of a printed chessboard, or writes the explicit field-of-view fallback, as the
`nerfoot-camera/1` file that a capture's `camera` is copied from; `record` writes the spin
from a camera into a capture; `boxes` finds the robot's box in every frame from the clip
alone; `readiness` says whether training on a capture will work (`nerfoot check-capture`).
No torch here.
"""
