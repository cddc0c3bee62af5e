"""Held-out image metrics: the box PSNR with and without the mask's edge band."""

from __future__ import annotations

import numpy as np

from trainer.nerf.metrics import mask_edge, view_metrics


def test_an_error_only_on_the_mask_edge_leaves_the_edge_free_psnr_perfect() -> None:
    mask = np.zeros((40, 50), dtype=bool)
    mask[10:30, 12:40] = True
    truth = np.where(mask[:, :, None], 0.6, 0.0).astype(np.float32)
    pred = truth.copy()
    pred[mask_edge(mask)] = 0.3  # a soft outline, as a render's edge is
    m = view_metrics(pred, truth, mask)
    assert m["psnr_box"] < 25.0
    assert m["psnr_box_ex_edge"] == 100.0
    pred[20, 20] = 0.0  # one wrong pixel well inside counts
    assert view_metrics(pred, truth, mask)["psnr_box_ex_edge"] < 50.0


def test_the_edge_band_is_one_pixel_each_side() -> None:
    mask = np.zeros((9, 9), dtype=bool)
    mask[2:7, 2:7] = True
    edge = mask_edge(mask)
    assert edge[4, 1] and edge[4, 2] and not edge[4, 3] and not edge[4, 0]
