"""The offline pipeline: calibration capture to model bundle (`nerfoot train`).

Modules that need torch import it themselves; importing this package does not.
"""

import os

# OpenMP threads that busy-wait between parallel regions (libgomp's default) make training
# several times slower when the cores are shared: measured 5 s vs 1 s per segmenter step on
# 2 loaded cores. Must be set before torch is first imported, hence here.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
