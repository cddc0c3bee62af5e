"""From a real camera to a capture: what a site needs before `nerfoot train` can run.

`lens` calibrates a camera's intrinsics (K and the 5-coefficient distortion) from a
recording of a printed chessboard, or writes the explicit field-of-view fallback, as the
`nerfoot-camera/1` file that a capture's `camera` is copied from. No torch here.
"""
