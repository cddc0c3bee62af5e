"""A stand-in robot and bundle for fast closed-loop tests at the simulated site.

No trained bundle exists in a test, and training one takes many minutes, so the tests that
drive through the gateway use a robot the colour-threshold model finds: a thin slab
painted red with a yellow front (the heading output points from the red to the yellow),
and a bundle of the simulator's truth around that model (`write_truth_bundle`: the world's
true cameras, the slab's true footprint). Everything after the model (fit, tracker,
planner, zenoh, receiver, physics) is the path a trained bundle takes.
"""

from __future__ import annotations

from pathlib import Path

from nerfoot.formats.bundle import Bundle

SLAB_THICKNESS_M = 0.02
"""The slab's thickness: 0.5 x 0.36 m and this thick (2.2 cm tall, lying 2 mm up), so its
silhouette is nearly its footprint from any camera. Nearly: the colour model finds its top
face too, which a camera sees shifted away from it by thickness x distance / height,
about 2 cm at 3 m (docs/site.md, Measured); a thinner slab shrinks that in proportion."""
_LIFT_M = 0.002


def slab_urdf(thickness_m: float = SLAB_THICKNESS_M) -> str:
    """The stand-in robot's URDF: the slab, red behind and yellow in front."""
    z, t = _LIFT_M + thickness_m / 2.0, thickness_m
    return f"""<?xml version="1.0"?>
<robot name="slab">
  <link name="base">
    <visual><origin xyz="-0.1 0 {z:g}"/><geometry><box size="0.3 0.36 {t:g}"/></geometry>
      <material name="red"><color rgba="0.9 0.12 0.12 1"/></material></visual>
    <collision><origin xyz="-0.1 0 {z:g}"/><geometry><box size="0.3 0.36 {t:g}"/></geometry>
    </collision>
    <visual><origin xyz="0.15 0 {z:g}"/><geometry><box size="0.2 0.36 {t:g}"/></geometry>
      <material name="yellow"><color rgba="0.95 0.95 0.1 1"/></material></visual>
    <collision><origin xyz="0.15 0 {z:g}"/><geometry><box size="0.2 0.36 {t:g}"/></geometry>
    </collision>
  </link>
</robot>
"""


CROP_SIZE = 96
"""The stand-in bundle's crop model input: the colour model at any size, so the closed
loop's tests drive through the crop path the gateway takes for a trained bundle."""
SPIN_FRAMES = 24
"""Frames of each camera's spin on which the bundle's pose error is measured (0.6 s a
camera; 24 frames gave 1.91 and 1.81 px on cam1 and cam2, 150 frames 1.92 and 1.82)."""


def write_standin(
    folder: Path, world: Path | None = None, thickness_m: float = SLAB_THICKNESS_M
) -> tuple[Path, Bundle]:
    """The slab's URDF (`thickness_m` thick) and its truth bundle (with a crop model) in
    `folder`: (URDF path, bundle), each camera's pose error measured as `nerfoot calibrate`
    measures it, on a simulated spin of the slab in that camera (the colour model's
    outline is not exact: about 2 px)."""
    from nerfoot.formats.bundle import load_bundle  # noqa: PLC0415
    from nerfoot.formats.capture import load_capture, load_truth  # noqa: PLC0415
    from nerfoot.sim.capture import generate_capture  # noqa: PLC0415
    from nerfoot.site.reach import write_truth_bundle  # noqa: PLC0415
    from trainer.calibrate.perception import record_pose_error  # noqa: PLC0415

    folder.mkdir(parents=True, exist_ok=True)
    urdf = folder / "slab.urdf"
    urdf.write_text(slab_urdf(thickness_m))
    root = folder / "bundle"
    bundle = write_truth_bundle(root, str(urdf), world, pose_error_px=None, crop_size=CROP_SIZE)
    for name in bundle.cameras:
        spin = folder / f"spin-{name}"
        generate_capture(spin, robot=str(urdf), world=world, camera=name, frames=SPIN_FRAMES)
        record_pose_error(root, name, load_truth(spin).poses, load_capture(spin).read_frames())
    return urdf, load_bundle(root)
