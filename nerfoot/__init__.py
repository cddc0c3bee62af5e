"""NeRFoot core: the command line and what the trainer, the gateway and the simulator share.

`nerfoot.geometry` (cameras, transforms, floor projection, footprint polygons, mask
metrics) and `nerfoot.formats` (the SPEC's capture, eval set and bundle files) are the one
place these are defined; nothing here imports torch.
"""

__version__ = "0.1.0"
