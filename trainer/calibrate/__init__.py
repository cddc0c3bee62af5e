"""`nerfoot calibrate`: add another camera to a trained bundle from a short capture of the
same robot spinning in that camera's view (docs/calibrate.md)."""

from trainer.calibrate.run import CalibrateOptions, Calibration, calibrate

__all__ = ["CalibrateOptions", "Calibration", "calibrate"]
