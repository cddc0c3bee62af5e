"""Image quality on held-out views: PSNR and SSIM, over the robot's box and the whole frame."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

Image = npt.NDArray[np.float32]
"""(H, W, 3) float in [0, 1]"""

_C1, _C2 = 0.01**2, 0.03**2


def psnr(pred: Image, truth: Image) -> float:
    """Peak signal-to-noise ratio in dB of images in [0, 1] (capped at 100 for equal ones)."""
    mse = float(np.mean((np.asarray(pred, np.float64) - np.asarray(truth, np.float64)) ** 2))
    return 100.0 if mse <= 1e-10 else float(-10.0 * np.log10(mse))


def ssim(pred: Image, truth: Image) -> float:
    """Structural similarity (Wang et al. 2004: 11x11 Gaussian window, sigma 1.5), channel mean."""
    a: npt.NDArray[np.float64] = np.asarray(pred, np.float64)
    b: npt.NDArray[np.float64] = np.asarray(truth, np.float64)

    def blur(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        return np.asarray(cv2.GaussianBlur(x, (11, 11), 1.5), dtype=np.float64)

    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a**2
    var_b = blur(b * b) - mu_b**2
    cov = blur(a * b) - mu_a * mu_b
    s = ((2 * mu_a * mu_b + _C1) * (2 * cov + _C2)) / (
        (mu_a**2 + mu_b**2 + _C1) * (var_a + var_b + _C2)
    )
    return float(s.mean())


def mask_box(mask: npt.NDArray[np.bool_], margin: int = 4) -> tuple[int, int, int, int] | None:
    """The bounding box (x0, y0, x1, y1), exclusive end, of a mask plus `margin`; None if empty."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    h, w = mask.shape
    return (
        max(0, int(xs.min()) - margin),
        max(0, int(ys.min()) - margin),
        min(w, int(xs.max()) + 1 + margin),
        min(h, int(ys.max()) + 1 + margin),
    )


def view_metrics(pred: Image, truth: Image, mask: npt.NDArray[np.bool_]) -> dict[str, float]:
    """PSNR and SSIM of a render against the masked truth, over the mask's box and the frame."""
    out = {"psnr_frame": psnr(pred, truth), "ssim_frame": ssim(pred, truth)}
    box = mask_box(mask)
    if box is not None:
        x0, y0, x1, y1 = box
        out["psnr_box"] = psnr(pred[y0:y1, x0:x1], truth[y0:y1, x0:x1])
        out["ssim_box"] = ssim(pred[y0:y1, x0:x1], truth[y0:y1, x0:x1])
    return out
