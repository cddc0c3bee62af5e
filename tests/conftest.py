"""Suite-wide collection rules.

The gateway environment (`make gateway-test`) installs only the base package: no torch, no
pybullet, no scipy. Test folders that need the trainer's or the simulator's libraries are not
collected there; everything that is collected and marked `gateway` must pass without them.
"""

from __future__ import annotations

import importlib.util

_NEEDS = {"trainer/*": "torch", "sim/*": "pybullet"}

collect_ignore_glob = [
    pattern for pattern, module in _NEEDS.items() if importlib.util.find_spec(module) is None
]
