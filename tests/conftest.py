"""Suite-wide collection rules and environment.

The gateway environment (`make gateway-test`) installs only the base package: no torch, no
pybullet, no scipy. Test folders that need the trainer's or the simulator's libraries are not
collected there; everything that is collected and marked `gateway` must pass without them.
"""

from __future__ import annotations

import importlib.util
import os

import pytest

# As `trainer/__init__.py` sets it for `nerfoot train`: a test module that imports torch
# before any trainer module would otherwise get libgomp's spinning threads, which on 2
# shared cores (load 3) made a 2-thread field step 1.8 s of CPU instead of 0.15-0.17.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

_NEEDS = {"trainer/*": "torch", "sim/*": "pybullet", "site/*": "pybullet"}

collect_ignore_glob = [
    pattern for pattern, module in _NEEDS.items() if importlib.util.find_spec(module) is None
]


@pytest.fixture(autouse=True)
def _private_state_dir(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every test (and every process it starts) keeps its persisted state (e-stop latches,
    replay counters) in a folder of its own: a latch left by one test must never stop the
    robots of the next, nor land in the home folder of whoever runs the suite."""
    monkeypatch.setenv("NERFOOT_STATE_DIR", str(tmp_path_factory.mktemp("state")))
