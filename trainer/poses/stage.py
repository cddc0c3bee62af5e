"""Stage poses: `DIR/poses.json` (T_cam_robot per frame) and `DIR/transforms.json`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import Field

from nerfoot.errors import InputError
from nerfoot.geometry import Camera
from trainer.masks.stage import MASK_NAME
from trainer.nerf.config import NerfSettings
from trainer.nerfstudio import write_transforms
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import Metrics, Stage, StageContext
from trainer.poses.anchor import (
    extent_along,
    hull_points,
    longer_axis_heading,
    place_floor,
    set_forward,
)
from trainer.poses.circle import fit_circle
from trainer.poses.fallback import circular_motion
from trainer.poses.photometric import PhotometricResult, refine_photometric
from trainer.poses.refine import refine, with_up
from trainer.poses.scene_lines import SceneFloor, angle_deg, scene_floor
from trainer.poses.sfm import SfmError, run_sfm
from trainer.poses.silhouettes import Silhouettes
from trainer.poses.spin import SpinModel

Floats = npt.NDArray[np.float64]

MAX_CIRCLE_RESIDUAL = 0.02
"""SfM camera centres farther than this (relative to the radius) from a circle: not a spin."""
MIN_ARC_DEG = 270.0
"""SfM must register frames over most of a turn; headings are not extrapolated further."""
PHOTOMETRIC = NerfSettings(
    density_res=96,
    feature_res=48,
    iterations=1000,
    batch_rays=2048,
    lr_pose=2e-3,
    holdout_every=0,
    eval_frames=0,
    spin_harmonics=2,
)
"""The photometric refinement's field: coarser and with smaller batches than stage nerf's
(more steps in the same time), twice its pose learning rate, two shared heading waves and
the spin rate learnt from every ray (`spin_harmonics`), every frame posed by the training
(none held out, none rendered for metrics), and 1000 steps.
Its floor contact decides the axis and moves with how far the field has trained: 96 voxels
(rows 1.2 cm) put the axis within 0.07-1.13 cm on six captures against 0.15-1.44 at 64
(docs/lab/2026-12-24-poses-sessions.md, "the tilt from the scene's lines")."""
SILHOUETTE_TILT_SIGMA_DEG = 1.0
"""The silhouette refinement's floor normal as the scene lines' prior: it was 0.3-2 deg off
on the simulated captures (docs/poses.md)."""


class PosesSettings(Settings):
    """Stage poses' settings."""

    sfm_features: int = Field(default=2048, description="Most SIFT features SfM keeps per frame.")
    sfm_overlap: int = Field(
        default=8,
        description="SfM matches each frame with this many next ones (and those a turn on).",
    )
    min_registered: float = Field(
        default=0.6,
        description="SfM must register this fraction of the frames, else the fallback poses.",
    )
    views: int = Field(
        default=24, description="Evenly spaced silhouettes that carve the visual hull."
    )
    refine_iters: int = Field(
        default=40, description="Iterations of the spin model's silhouette refinement."
    )
    photometric: NerfSettings | None = Field(
        default=PHOTOMETRIC,
        description="The photometric refinement's field and its training (None: no refinement).",
    )
    scene_lines: bool = Field(
        default=True, description="Hold the floor normal where the scene's lines pin it."
    )


PROFILES = {
    "quick": PosesSettings(),
    "full": PosesSettings(
        sfm_features=4096,
        sfm_overlap=12,
        views=48,
        refine_iters=200,
        photometric=PHOTOMETRIC.model_copy(update={"iterations": 2400}),
    ),
}
"""Stage poses' settings per `nerfoot train --profile`."""

PosesContext = StageContext[PosesSettings]


class PosesStage(Stage[PosesSettings]):
    """Camera poses relative to the robot: SfM + spin model, or the silhouette fallback."""

    name = "poses"
    needs = ("masks",)
    capture_inputs = ("camera", "fps", "video", "scale", "facing_camera_frame")
    outputs = ("poses.json", "transforms.json", "images")
    version = 22
    settings_model = PosesSettings
    profiles = PROFILES

    def run(self, ctx: PosesContext) -> Metrics:
        """Estimate, anchor and refine the spin model; write the poses atomically."""
        capture = ctx.capture
        s = ctx.settings
        masks = _read_masks(ctx)
        sil = Silhouettes(masks, capture.camera)
        frames = capture.load_frames()
        n = capture.frame_count
        views = silhouette_views(masks, s.views)
        model, path, figures = self._initial(ctx, frames, masks, sil, views)
        model = _fill_angles(model, n)
        model = self._anchor(ctx, model, sil, views)
        hull = hull_points(model, sil, views)
        forward = None
        if capture.facing_camera_frame is None:
            forward = longer_axis_heading(hull)
            ctx.note("no facing_camera_frame: forward is the hull's longer horizontal axis")
        model = set_forward(model, capture.facing_camera_frame, forward)
        model = self._scale_by_length(ctx, model, sil, views)
        model, refined = refine(
            model,
            sil,
            views,
            iters=s.refine_iters,
            progress=ctx.progress,
            anchor=lambda m: self._scale_by_length(
                ctx, self._anchor(ctx, m, sil, views), sil, views
            ),
        )
        figures.update(refined)
        # Refinement turns all angles a little together (it has no reason not to): the
        # facing frame defines forward, so put its heading back to 0.
        model = set_forward(model, capture.facing_camera_frame, None)
        floor = self._scene_floor(ctx, frames, masks, model.up)
        held = np.zeros((0, 3))
        if floor is not None:
            figures.update(floor.figures())
            model = with_up(model, floor.up)
            model = self._scale_by_length(ctx, self._anchor(ctx, model, sil, views), sil, views)
            held = floor.pinned
        found = self._photometric(ctx, model, frames, masks, held_tilt=held)
        if found is not None:
            figures.update(found.figures)
            model = found.model
            if not found.field_floor:
                model = self._anchor(ctx, model, sil, views)
            model = self._scale_by_length(ctx, model, sil, views)
            model = set_forward(model, capture.facing_camera_frame, None)
        poses = [{"frame": f, "T_cam_robot": model.T_cam_robot(f).tolist()} for f in range(n)]
        ctx.write_json("poses.json", poses)
        with ctx.output_dir("images") as tmp:
            for f in range(n):
                cv2.imwrite(str(tmp / MASK_NAME.format(f)), frames[f])
        write_transforms(ctx.path("transforms.json"), capture, model, MASK_NAME)
        figures.update(
            {
                "path": path,
                "posed": len(poses),
                "camera_height_m": round(model.camera_height, 4),
                "tilt_deg": round(float(np.degrees(model.tilt)), 3),
            }
        )
        return figures

    @staticmethod
    def _scene_floor(
        ctx: PosesContext, frames: npt.NDArray[np.uint8], masks: npt.NDArray[np.bool_], up: Floats
    ) -> SceneFloor | None:
        """The floor normal from the scene's lines (`scene_lines`), `up` (the silhouettes')
        its prior, where they pin it in at least one direction; else None, and the images
        decide the tilt."""
        if not ctx.settings.scene_lines:
            return None
        grey = np.stack([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames])
        found = scene_floor(grey, masks, ctx.capture.camera, up, SILHOUETTE_TILT_SIGMA_DEG)
        if found is None or not len(found.pinned):
            why = "no vertical or floor line family" if found is None else "too few lines"
            ctx.note(f"poses: floor normal from the images alone, not the scene's lines: {why}")
            return None
        turn = angle_deg(found.up, up)
        ctx.note(
            f"poses: floor normal from the scene's lines "
            f"({found.figures()['scene_line_families']} families) in {len(found.pinned)} of 2 "
            f"directions, {turn:.2f} deg from the silhouettes'; held there"
        )
        return found

    @staticmethod
    def _photometric(
        ctx: PosesContext,
        model: SpinModel,
        frames: npt.NDArray[np.uint8],
        masks: npt.NDArray[np.bool_],
        *,
        held_tilt: Floats,
    ) -> PhotometricResult | None:
        """The silhouette model refined on the frames' colours (`refine_photometric`);
        None where the profile turns it off or no field can be carved from the model."""
        if ctx.settings.photometric is None:
            return None
        try:
            found = refine_photometric(
                ctx.capture,
                model,
                frames,
                masks,
                ctx.settings.photometric,
                held_tilt=held_tilt,
                track=lambda steps, total: ctx.progress.track(steps, total, "photometric"),
            )
        except ValueError as exc:
            ctx.note(f"poses: photometric refinement not used: {exc}")
            return None
        floor = "the field's contact" if found.field_floor else "the silhouettes (no contact)"
        ctx.note(
            f"poses refined photometrically: {found.figures['photometric_iterations']} field "
            f"steps, floor from {floor}"
        )
        return found

    @staticmethod
    def _anchor(
        ctx: PosesContext, model: SpinModel, sil: Silhouettes, views: list[int]
    ) -> SpinModel:
        """Floor through the robot's lowest point; metric scale from the camera height."""
        model = place_floor(model, sil, views)
        height = ctx.capture.camera_height_m
        return model.scaled(height / model.camera_height) if height is not None else model

    @staticmethod
    def _scale_by_length(
        ctx: PosesContext, model: SpinModel, sil: Silhouettes, views: list[int]
    ) -> SpinModel:
        """Metric scale from the robot's length along its forward axis, where given."""
        length_m = ctx.capture.robot_length_m
        if length_m is None:
            return model
        return model.scaled(length_m / extent_along(hull_points(model, sil, views), 0.0))

    def _initial(
        self,
        ctx: PosesContext,
        frames: npt.NDArray[np.uint8],
        masks: npt.NDArray[np.bool_],
        sil: Silhouettes,
        views: list[int],
    ) -> tuple[SpinModel, str, dict[str, Any]]:
        """The spin model before anchoring: from SfM when it registers enough, else fallback."""
        s = ctx.settings
        n = len(frames)
        figures: dict[str, Any] = {}
        why = ""
        try:
            sfm = run_sfm(
                frames,
                masks,
                ctx.capture.camera,
                ctx.scratch,
                overlap=s.sfm_overlap,
                max_features=s.sfm_features,
            )
        except SfmError as exc:
            sfm, why = None, str(exc)
        registered = len(sfm.frames) if sfm else 0
        figures["sfm_registered"] = registered
        if sfm is not None and registered >= s.min_registered * n:
            try:
                fit = fit_circle(sfm)
            except ValueError as exc:
                why = str(exc)
            else:
                if fit.residual_rel < MAX_CIRCLE_RESIDUAL and fit.arc_deg >= MIN_ARC_DEG:
                    ctx.note(
                        f"poses from SfM: {registered}/{n} frames registered, circle residual "
                        f"{100 * fit.residual_rel:.2f} % of radius over {fit.arc_deg:.0f} deg"
                    )
                    figures["circle_residual_pct"] = round(100 * fit.residual_rel, 3)
                    return fit.model, "sfm", figures
                why = (
                    f"the SfM cameras do not lie on a circle (residual "
                    f"{100 * fit.residual_rel:.1f} %, arc {fit.arc_deg:.0f} deg)"
                )
        elif not why:
            why = f"SfM registered {registered} of {n} frames (needs {s.min_registered:.0%})"
        ctx.note(f"poses from the feature-free circular-motion fallback: {why}")
        height = ctx.capture.camera_height_m or 1.0
        model = circular_motion(masks, sil, views, height=height, progress=ctx.progress)
        return model, "fallback", figures


def _read_masks(ctx: PosesContext) -> npt.NDArray[np.bool_]:
    return read_masks(ctx.path("masks"), ctx.capture.camera, ctx.capture.frame_count)


def read_masks(folder: Path, cam: Camera, frame_count: int) -> npt.NDArray[np.bool_]:
    """Stage masks' `folder` as (frames, height, width) booleans; InputError for a mask
    that is missing or of another size than the camera's image."""
    out = np.zeros((frame_count, cam.height, cam.width), dtype=bool)
    for f in range(frame_count):
        path = folder / MASK_NAME.format(f)
        m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if m is None or m.shape != out.shape[1:]:
            raise InputError("mask is missing or has the wrong size", path=path)
        out[f] = m > 0
    return out


def silhouette_views(masks: npt.NDArray[np.bool_], count: int) -> list[int]:
    """Evenly spaced frames with a usable silhouette, for the visual-hull computations."""
    usable = [f for f in range(len(masks)) if masks[f].sum() > 50]
    if len(usable) < 4:
        raise InputError("fewer than 4 frames have a robot mask: cannot estimate poses")
    pick = np.linspace(0, len(usable) - 1, min(count, len(usable))).round().astype(int)
    return sorted({usable[i] for i in pick})


def _fill_angles(model: SpinModel, n: int) -> SpinModel:
    """Headings for every frame: unposed frames interpolated (or extrapolated) in time."""
    known = sorted(model.angles)
    if len(known) == n:
        return model
    a = np.unwrap([model.angles[f] for f in known])
    frames = np.arange(n, dtype=np.float64)
    filled = np.interp(frames, known, a)
    if len(known) >= 2:
        k = min(5, len(known))
        head, tail = frames < known[0], frames > known[-1]
        slope = np.polyfit(known[:k], a[:k], 1)[0]
        filled[head] = a[0] + slope * (frames[head] - known[0])
        slope = np.polyfit(known[-k:], a[-k:], 1)[0]
        filled[tail] = a[-1] + slope * (frames[tail] - known[-1])
    return SpinModel(up=model.up, axis_floor=model.axis_floor, angles=dict(enumerate(filled)))
