"""`nerfoot experiment robots`: the whole trainer on generated robots, every target per robot.

Each robot is drawn by `nerfoot.sim.robot_gen` from its seed, captured spinning in the
shipped room by a camera whose height and distance are drawn from the same seed (so the
rules meet viewpoints they were not chosen on), trained, and scored against the
simulator's truth. Robot seeds from `HELD_OUT_FROM` on are the held-out set: nobody looks
at them while choosing a rule, and the report gives their pass rate apart.

Resumable: each robot's row is written when it is done (`robot-<seed>/row.json`), and a
robot whose row exists is not run again; the trainer's own stages resume as ever.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nerfoot.atomic import write_json, write_text
from nerfoot.sim.capture import Placement, generate_capture
from nerfoot.sim.robot_gen import generate_robot
from trainer.footprint.evaluate import evaluate_footprint
from trainer.pipeline.runner import run_pipeline
from trainer.poses.evaluate import evaluate_poses, mask_scores

log = logging.getLogger(__name__)

HELD_OUT_FROM = 1000
"""Robot seeds >= this are held out: reported apart, never used to choose a rule."""
CAMERA_HEIGHT_M = (2.0, 4.0)
"""Camera heights drawn for the captures: a CCTV camera on a wall or ceiling."""
CAMERA_DISTANCE_M = (2.5, 5.5)
"""Camera-to-robot distances drawn (floor distance): the capture guide's working range."""
ROW_JSON = "row.json"


@dataclass(frozen=True)
class Target:
    """One of issue 26's targets: a figure of the row, its bound, and which side passes."""

    name: str
    figure: str
    bound: float
    at_most: bool = True

    def passes(self, value: float | None) -> bool | None:
        """Whether `value` meets the target (None: the figure was not measured)."""
        if value is None:
            return None
        return value <= self.bound if self.at_most else value >= self.bound


TARGETS = (
    Target("masks", "mask_iou_mean", 0.95, at_most=False),
    Target("spin", "spin_angle_rms_deg", 0.5),
    Target("tilt", "camera_tilt_error_deg", 0.5),
    Target("footprint IoU", "footprint_iou", 0.95, at_most=False),
    Target("excess", "excess_m", 0.02),
    Target("uncovered", "uncovered_truth_pct", 0.2),
    Target("time", "train_seconds", 900.0),
    Target("PSNR", "psnr_box_ex_edge", 30.0, at_most=False),
)
"""Issue 26's targets, for every robot: masks, poses, footprint, time and the field."""


def placement_for(seed: int) -> Placement:
    """The capture camera of robot `seed`: its height and distance drawn from the seed."""
    rng = np.random.default_rng([seed, 26])
    return Placement(
        distance_m=float(rng.uniform(*CAMERA_DISTANCE_M)),
        height_m=float(rng.uniform(*CAMERA_HEIGHT_M)),
    )


def _figures(work: Path, capture: Path) -> dict[str, float | None]:
    """The figures a row is judged on, as far as the stages that ran give them."""
    out: dict[str, float | None] = {t.figure: None for t in TARGETS}
    if (work / "poses.json").exists():
        poses = evaluate_poses(work, capture)  # its masks' scores too
        out["mask_iou_mean"] = poses["mask_iou_mean"]
        out["spin_angle_rms_deg"] = poses["spin_angle_rms_deg"]
        out["camera_tilt_error_deg"] = poses["camera_tilt_error_deg"]
    elif (work / "masks").is_dir():
        ious, _ = mask_scores(work, capture / "truth" / "masks")
        out["mask_iou_mean"] = round(float(ious.mean()), 4)
    if (work / "footprint.json").exists():
        fp = evaluate_footprint(work, capture)
        out["footprint_iou"] = fp["iou"]
        out["excess_m"] = fp["excess_m"]
        out["uncovered_truth_pct"] = fp["uncovered_truth_pct"]
    metrics = work / "field" / "metrics.json"
    if metrics.exists():
        out["psnr_box_ex_edge"] = json.loads(metrics.read_text())["psnr_box_ex_edge"]
    return out


def run_robot(seed: int, folder: Path, *, profile: str, until: str, frames: int) -> dict[str, Any]:
    """Generate, capture, train and score robot `seed` in `folder`; its row."""
    row_path = folder / ROW_JSON
    if row_path.exists():
        row: dict[str, Any] = json.loads(row_path.read_text())
        return row
    folder.mkdir(parents=True, exist_ok=True)
    robot = generate_robot(seed, folder / "robot.urdf")
    placement = placement_for(seed)
    capture = folder / "capture"
    if not (capture / "capture.json").exists():
        generate_capture(
            capture, robot=robot["urdf"], seed=seed, placement=placement, frames=frames
        )
    started = time.perf_counter()
    run_pipeline(capture, folder / "work", until=until, profile=profile)
    figures = _figures(folder / "work", capture)
    figures["train_seconds"] = (
        round(time.perf_counter() - started, 1) if until == "bundle" else None
    )
    row = {
        "seed": seed,
        "set": "held-out" if seed >= HELD_OUT_FROM else "tuning",
        "robot": robot,
        "camera": {"height_m": placement.height_m, "distance_m": placement.distance_m},
        "figures": figures,
        "passes": {t.name: t.passes(figures[t.figure]) for t in TARGETS},
    }
    write_json(row_path, row)
    return row


def _pass_rates(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per set: robots, how many meet every measured target, and each target's rate."""
    out: dict[str, dict[str, Any]] = {}
    for name in ("tuning", "held-out"):
        rows_in = [r for r in rows if r["set"] == name]
        if not rows_in:
            continue
        every = [all(v is not False for v in r["passes"].values()) for r in rows_in]
        per_target = {}
        for t in TARGETS:
            judged = [r["passes"][t.name] for r in rows_in if r["passes"][t.name] is not None]
            if judged:
                per_target[t.name] = round(sum(judged) / len(judged), 3)
        out[name] = {
            "robots": len(rows_in),
            "pass_all": sum(every),
            "pass_rate": round(sum(every) / len(rows_in), 3),
            "per_target": per_target,
        }
    return out


def _cell(value: float | None, ok: bool | None) -> str:
    if value is None:
        return "-"
    return f"{value:.3g}{'' if ok else ' ✗'}"


def table_markdown(rows: list[dict[str, Any]], rates: dict[str, dict[str, Any]]) -> str:
    """The report: one row per robot (✗ marks a missed target), then the pass rates."""
    head = ["seed", "set", "robot", "camera"] + [
        f"{t.name} ({'<=' if t.at_most else '>='} {t.bound:g})" for t in TARGETS
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in rows:
        rb, cam = r["robot"], r["camera"]
        desc = (
            f"{rb['body']} {rb['length_m']:.2f}x{rb['width_m']:.2f}x{rb['height_m']:.2f} m, "
            f"{rb['layout']}{' out' if rb['wheels_outboard'] else ''}"
        )
        cells = [
            str(r["seed"]),
            r["set"],
            desc,
            f"{cam['height_m']:.1f} m up, {cam['distance_m']:.1f} m",
        ]
        cells += [_cell(r["figures"][t.figure], r["passes"][t.name]) for t in TARGETS]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for name, rate in rates.items():
        lines.append(
            f"- {name}: {rate['pass_all']} of {rate['robots']} robots meet every measured "
            f"target ({100 * rate['pass_rate']:.0f} %)"
        )
    return "\n".join(lines) + "\n"


def run_robots(
    count: int,
    seed: int,
    out: Path,
    *,
    profile: str = "quick",
    until: str = "bundle",
    frames: int = 150,
) -> dict[str, Any]:
    """Robots `seed` .. `seed + count - 1` through the trainer; the report, also written to
    `out/table.md` and `out/robots.json`."""
    rows = [
        run_robot(s, out / f"robot-{s}", profile=profile, until=until, frames=frames)
        for s in range(seed, seed + count)
    ]
    rates = _pass_rates(rows)
    report = {"profile": profile, "until": until, "rows": rows, "sets": rates}
    write_json(out / "robots.json", report)
    write_text(out / "table.md", table_markdown(rows, rates))
    return report
