"""`nerfoot site register` on the real path: the stand-in slab carried through cam1 and
cam2's overlap in the simulated room, tracked from rendered frames by the gateway daemon,
logged by its track_log, registered from the log and judged by the simulator's truth."""

from __future__ import annotations

from pathlib import Path

import pytest

from nerfoot.site.registration import registration_drive
from nerfoot.site.standin import write_standin

FLAT_M = 0.005
"""A 5 mm slab: the colour model's silhouette of the tests' 2 cm one lies about 2 cm
beyond its footprint, away from each camera, which biases the registration about 4 cm
(docs/site.md, Measured); this one's bias is a few millimetres."""


@pytest.mark.slow
def test_register_recovers_cam1_to_cam2_within_3cm_and_half_a_degree(tmp_path: Path) -> None:
    urdf, bundle = write_standin(tmp_path / "standin", thickness_m=FLAT_M)
    result = registration_drive(bundle.root, str(urdf), tmp_path / "drive", seed=0, seconds=20.0)
    assert result.error_m < 0.03 and result.error_deg < 0.5, result.to_json()
    assert result.registration.registered["cam2"].via == "cam1"
    assert (tmp_path / "drive" / "site.toml").is_file()
    assert all(e["bias_m"] < 0.01 for e in result.pose_errors.values())
