"""The footprint segmenter: a U-Net-like encoder-decoder of plain 3x3 convolutions.

Plain convolutions with BatchNorm (folded into the convolutions at export) and ReLU
quantise well and run fast in onnxruntime's int8 kernels; depthwise convolutions would
save FLOPs but int8 depthwise kernels are memory-bound on CPUs. The decoder upsamples by
nearest-neighbour resize (or a 2x2 transposed convolution, `upsample="deconv"`) and adds
the encoder's skip connections. Outputs: footprint logits at half the input resolution
([N, 1, H/2, W/2]; consumers resize them bilinearly) and the heading's (cos, sin) [N, 2]
from the bottleneck's features, average- and max-pooled over the image (the max keeps
the robot's features from being diluted by the background).
"""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import Field
from torch import Tensor, nn

from trainer.pipeline.settings import Settings


class ModelConfig(Settings):
    """Architecture and input contract of a segmenter."""

    width: int = Field(default=192, description="input width, pixels (a multiple of 16)")
    height: int = Field(default=144, description="input height, pixels (a multiple of 16)")
    channels: tuple[int, int, int, int] = Field(
        default=(16, 24, 48, 96),
        description="feature channels at strides 2, 4, 8 and 16",
    )
    upsample: Literal["nearest", "deconv"] = Field(
        default="nearest",
        description=(
            'decoder upsampling: "nearest" resize or "deconv" (2x2 transposed convolution)'
        ),
    )
    mean: tuple[float, float, float] = Field(
        default=(0.45, 0.45, 0.45), description="RGB mean subtracted from the [0, 1] input"
    )
    std: tuple[float, float, float] = Field(
        default=(0.25, 0.25, 0.25), description="RGB deviation the input is divided by"
    )


def conv_bn_relu(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    """3x3 convolution, BatchNorm, ReLU."""
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class Up(nn.Module):
    """Upsample x2 to the skip's channels and add the skip, then a 3x3 convolution."""

    def __init__(self, cin: int, cout: int, mode: str) -> None:
        super().__init__()
        if mode == "deconv":
            self.up: nn.Module = nn.Sequential(
                nn.ConvTranspose2d(cin, cout, 2, stride=2, bias=False),
                nn.BatchNorm2d(cout),
                nn.ReLU(inplace=True),
            )
        elif mode == "nearest":
            self.up = nn.Sequential(
                nn.Conv2d(cin, cout, 1, bias=False),
                nn.BatchNorm2d(cout),
                nn.ReLU(inplace=True),
                nn.Upsample(scale_factor=2, mode="nearest"),
            )
        else:
            raise ValueError(f"unknown upsample mode {mode!r}")
        self.fuse = conv_bn_relu(cout, cout)

    def forward(self, x: Tensor, skip: Tensor) -> Tensor:
        """Upsampled `x` plus `skip`, fused."""
        out: Tensor = self.fuse(self.up(x) + skip)
        return out


class Segmenter(nn.Module):
    """Footprint logits [N, 1, H/2, W/2] and heading (cos, sin) [N, 2] from an RGB image."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        if config.width % 16 or config.height % 16:
            raise ValueError("input width and height must be multiples of 16")
        c1, c2, c3, c4 = config.channels
        self.config = config
        self.enc1 = conv_bn_relu(3, c1, 2)
        self.enc2 = nn.Sequential(conv_bn_relu(c1, c2, 2), conv_bn_relu(c2, c2))
        self.enc3 = nn.Sequential(conv_bn_relu(c2, c3, 2), conv_bn_relu(c3, c3))
        self.enc4 = nn.Sequential(conv_bn_relu(c3, c4, 2), conv_bn_relu(c4, c4))
        self.up3 = Up(c4, c3, config.upsample)
        self.up2 = Up(c3, c2, config.upsample)
        self.up1 = Up(c2, c1, config.upsample)
        self.mask_head = nn.Conv2d(c1, 1, 1)
        self.heading_head = nn.Linear(2 * c4, 2)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(footprint logits, heading) of a normalised image batch [N, 3, H, W]."""
        f1 = self.enc1(x)
        f2 = self.enc2(f1)
        f3 = self.enc3(f2)
        f4 = self.enc4(f3)
        d = self.up1(self.up2(self.up3(f4, f3), f2), f1)
        logits: Tensor = self.mask_head(d)
        pooled = torch.cat([torch.mean(f4, dim=(2, 3)), torch.amax(f4, dim=(2, 3))], dim=1)
        heading: Tensor = self.heading_head(pooled)
        return logits, heading
