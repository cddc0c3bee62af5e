"""fp32 ONNX export of a trained segmenter, with BatchNorm folded, checked against PyTorch.

Optionally the exported graph averages the network with itself on the mirrored image
(test-time augmentation inside the graph, so every consumer gets it with the same I/O
contract): on `make demo`'s bundle int8 CCR 0.9303 -> 0.9346 for about twice the compute
(docs/segmenter.md, Flip averaging).
"""

from __future__ import annotations

import copy
import logging
from pathlib import Path

import numpy as np
import numpy.typing as npt
import onnxruntime as ort
import torch
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from trainer.segmenter.model import Segmenter

log = logging.getLogger(__name__)

INPUT_NAME = "image"
LOGITS_NAME = "footprint_logits"
HEADING_NAME = "heading"
OPSET = 17
PARITY_ATOL = 1e-3
"""fp32 ONNX vs PyTorch: largest allowed absolute difference of any output value."""


def fold_batchnorm(model: Segmenter) -> Segmenter:
    """A copy of `model` (eval mode) with every BatchNorm folded into the convolution
    before it, so the exported graph (and its quantised copy) has no BatchNorm nodes."""
    folded = copy.deepcopy(model).eval()
    for module in folded.modules():
        if not isinstance(module, nn.Sequential):
            continue
        children = list(module)
        for i in range(len(children) - 1):
            conv, bn = children[i], children[i + 1]
            if isinstance(conv, nn.Conv2d | nn.ConvTranspose2d) and isinstance(bn, nn.BatchNorm2d):
                module[i] = fuse_conv_bn_eval(
                    conv, bn, transpose=isinstance(conv, nn.ConvTranspose2d)
                )
                module[i + 1] = nn.Identity()
    return folded


class FlipAveraged(nn.Module):
    """A segmenter averaged with itself on the horizontally mirrored image: the logits
    mirrored back, the mirrored heading's angle negated."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model
        self.register_buffer("mirror", torch.tensor([1.0, -1.0]))

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(footprint logits, heading) of a batch-1 image [1, 3, H, W]."""
        logits, heading = self.model(torch.cat([x, x.flip(3)], dim=0))
        averaged = 0.5 * (logits[:1] + logits[1:].flip(3))
        return averaged, 0.5 * (heading[:1] + heading[1:] * self.mirror)


def deployed(model: Segmenter, flip_average: bool = False) -> nn.Module:
    """What a bundle ships: `model` with BatchNorm folded, and flip-averaged if asked."""
    folded = fold_batchnorm(model)
    return FlipAveraged(folded).eval() if flip_average else folded


def export_onnx(model: Segmenter, path: Path, flip_average: bool = False) -> None:
    """Write `deployed(model, flip_average)` as a batch-1 fp32 ONNX file with SPEC's input
    and output names."""
    cfg = model.config
    dummy = torch.zeros(1, 3, cfg.height, cfg.width)
    torch.onnx.export(
        deployed(model, flip_average),
        (dummy,),
        str(path),
        input_names=[INPUT_NAME],
        output_names=[LOGITS_NAME, HEADING_NAME],
        opset_version=OPSET,
        dynamo=False,
        do_constant_folding=True,
    )
    log.info("exported %s (%d bytes)", path, path.stat().st_size)


def parity(
    model: Segmenter,
    onnx_path: Path,
    batch: npt.NDArray[np.float32],
    flip_average: bool = False,
) -> float:
    """Largest absolute difference between PyTorch (the unfolded `model`, flip-averaged as
    exported) and onnxruntime (fp32) outputs over the normalised images `batch` [N, 3, H, W]."""
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    reference: nn.Module = FlipAveraged(model.eval()) if flip_average else model.eval()
    worst = 0.0
    with torch.no_grad():
        for x in batch:
            logits, heading = reference(torch.from_numpy(x[None]))
            o_logits, o_heading = session.run([LOGITS_NAME, HEADING_NAME], {INPUT_NAME: x[None]})
            worst = max(
                worst,
                float(np.abs(o_logits - logits.numpy()).max()),
                float(np.abs(o_heading - heading.numpy()).max()),
            )
    return worst
