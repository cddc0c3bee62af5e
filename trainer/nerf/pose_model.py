"""Joint pose refinement: camera poses as differentiable functions of a few parameters.

Three modes (`NerfSettings.refine`):
- `off`: the poses as given;
- `se3`: a free correction per frame, applied in the camera frame (nerfstudio's SO3xR3,
  the paper's "default optimiser");
- `plane`: the spin constraint (the paper's "plane opt."): one camera pose over a floor
  frame shared by all frames, a shared correction of the spin axis in the robot frame,
  and one spin angle per frame: `T_cam_robot_i = T_cam_floor @ Rz(yaw_i) @ T_axis_robot`.

A field and its poses can turn together about the spin axis without changing a render,
so the plane model leaves that freedom to no parameter: the shared camera is not turned
about the floor's z axis, and the spin angle of an `anchor` view (the capture's
`facing_camera_frame`, where forward is known) is held; `se3` holds that view's whole
correction. Left free, the heading drifted by
0.7 degrees during training and the footprint came out turned by 2 degrees (docs/nerf.md).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn

from nerfoot.geometry.transforms import invert
from trainer.nerf.plane import Poses, fit_plane, yaw_of


def so3_exp(w: Tensor) -> Tensor:
    """Rotation matrices (B, 3, 3) of axis-angle vectors (B, 3) (exact, smooth at zero)."""
    zero = torch.zeros_like(w[:, 0])
    skew = torch.stack(
        [zero, -w[:, 2], w[:, 1], w[:, 2], zero, -w[:, 0], -w[:, 1], w[:, 0], zero], dim=-1
    ).view(-1, 3, 3)
    out: Tensor = torch.linalg.matrix_exp(skew)
    return out


def _rz(yaw: Tensor) -> Tensor:
    c, s = torch.cos(yaw), torch.sin(yaw)
    o, z = torch.ones_like(yaw), torch.zeros_like(yaw)
    return torch.stack([c, -s, z, s, c, z, z, z, o], dim=-1).view(-1, 3, 3)


class PoseModel(nn.Module):
    """Camera poses of N frames; `forward()` gives `(R_robot_cam (N,3,3), t_robot_cam (N,3))`."""

    mode = "off"
    base_robot_cam: Tensor
    held: Tensor

    def __init__(self, poses: Poses, anchor: int | None = None) -> None:
        super().__init__()
        base = torch.as_tensor(np.stack([invert(T) for T in poses]), dtype=torch.float32)
        self.register_buffer("base_robot_cam", base)
        held = torch.zeros(len(poses), dtype=torch.bool)
        if anchor is not None:
            held[anchor] = True
        self.register_buffer("held", held)
        """The `anchor` view, whose correction is held at none: the gauge's reference."""

    def forward(self) -> tuple[Tensor, Tensor]:
        """Camera-to-robot rotations and camera centres in the robot frame."""
        return self.base_robot_cam[:, :3, :3], self.base_robot_cam[:, :3, 3]

    def poses(self) -> Poses:
        """The current T_cam_robot (N, 4, 4), float64."""
        with torch.no_grad():
            R, t = self()
        T = np.tile(np.eye(4), (R.shape[0], 1, 1))
        T[:, :3, :3] = R.double().cpu().numpy()
        T[:, :3, 3] = t.double().cpu().numpy()
        return np.stack([invert(x) for x in T])


class SE3Poses(PoseModel):
    """A free 6-DoF correction per frame, right-multiplied onto camera-to-robot."""

    mode = "se3"

    def __init__(self, poses: Poses, anchor: int | None = None) -> None:
        super().__init__(poses, anchor)
        self.delta = nn.Parameter(torch.zeros(len(poses), 6))

    def forward(self) -> tuple[Tensor, Tensor]:
        """Corrected camera-to-robot rotations and camera centres."""
        R0, t0 = self.base_robot_cam[:, :3, :3], self.base_robot_cam[:, :3, 3]
        delta = torch.where(self.held[:, None], torch.zeros_like(self.delta), self.delta)
        R = R0 @ so3_exp(delta[:, :3])
        t = t0 + (R0 @ delta[:, 3:, None]).squeeze(-1)
        return R, t


class PlanePoses(PoseModel):
    """The spin constraint: shared camera-over-floor pose and axis, one spin angle per frame."""

    mode = "plane"
    T_cam_floor0: Tensor
    yaw0: Tensor
    spin_basis: Tensor
    tilt_free: Tensor

    def __init__(
        self,
        poses: Poses,
        anchor: int | None = None,
        held: npt.ArrayLike = (),
        harmonics: int = 0,
    ) -> None:
        super().__init__(poses, anchor)
        T_cf, yaws = fit_plane(poses)
        self.register_buffer("tilt_free", _tilt_projection(T_cf[:3, :3], held), persistent=False)
        """(2, 2) projection of the floor frame's turn: the floor normal keeps its given
        value along the `held` camera-frame directions (known from the scene's lines)."""
        self.axis_tilt_free = 0.0 if np.size(held) else 1.0
        """A robot spinning on a floor whose normal is known does not wobble about it."""
        self.register_buffer("T_cam_floor0", torch.as_tensor(T_cf, dtype=torch.float32))
        self.yaw = nn.Parameter(torch.as_tensor(yaws, dtype=torch.float32))
        self.register_buffer("yaw0", self.yaw.detach().clone())
        self.camera_delta = nn.Parameter(torch.zeros(5))
        """Turn of the floor frame about its x and y axes, and its shift (x, y, z)."""
        self.axis_delta = nn.Parameter(torch.zeros(4))
        """Tilt (about x, y) and offset (x, y) of the spin axis in the robot frame."""
        self.harmonics = harmonics
        if harmonics > 0:
            basis = _spin_basis(np.unwrap(yaws), harmonics)
            self.register_buffer("spin_basis", torch.as_tensor(basis), persistent=False)
            self.spin_waves = nn.Parameter(torch.zeros(basis.shape[1]))
            """Amplitudes (radians) of `spin_basis`: shared heading corrections."""

    def spin(self) -> Tensor:
        """The spin angles (N,), the anchor view's held at its given value.

        A heading error that varies smoothly with the heading (once a turn: 1 degree on cam1
        seed 3; docs/lab/2026-12-24-poses-sessions.md, "shared heading modes") is a mode of
        every frame together, but each frame's angle learns from its own few rays of a batch
        (about 14 of 2048): the shared waves (`_spin_basis`) learn it from all of them."""
        spin = torch.where(self.held, self.yaw0, self.yaw)
        if self.harmonics == 0:
            return spin
        wave = self.spin_basis @ self.spin_waves
        if bool(self.held.any()):
            wave = wave - wave[self.held].mean()
        return spin + wave

    def share_from(self, other: PlanePoses) -> None:
        """Take the camera and axis of `other` (frozen): only the spin angles stay free."""
        self.T_cam_floor0.copy_(other.T_cam_floor0)
        self.tilt_free.copy_(other.tilt_free)
        self.axis_tilt_free = other.axis_tilt_free
        with torch.no_grad():
            self.camera_delta.copy_(other.camera_delta)
            self.axis_delta.copy_(other.axis_delta)
        self.camera_delta.requires_grad_(False)
        self.axis_delta.requires_grad_(False)
        with torch.no_grad():
            R_cf, _ = self.cam_floor()
            R_ax = self._axis()[0]
            R_cr = self.base_robot_cam[:, :3, :3].transpose(1, 2)
            rel = (R_cf.t()[None] @ R_cr @ R_ax.t()[None]).double().cpu().numpy()
            self.yaw.copy_(torch.as_tensor([yaw_of(R) for R in rel], dtype=torch.float32))
            self.yaw0.copy_(self.yaw)

    def _axis(self) -> tuple[Tensor, Tensor]:
        """The shared axis correction: rotation (3, 3) and offset (3,) in the robot frame."""
        zero = torch.zeros_like(self.axis_delta[:1])
        R_ax = so3_exp(torch.cat([self.axis_tilt_free * self.axis_delta[:2], zero])[None])[0]
        return R_ax, torch.cat([self.axis_delta[2:], zero])

    def cam_floor(self) -> tuple[Tensor, Tensor]:
        """The shared camera pose over the floor frame: rotation (3, 3), translation (3,).

        The correction turns and shifts the floor frame about its origin on the spin axis
        (right-multiplied), not the camera about its centre: a wrong tilt of the axis seen
        from the camera is then one parameter, where in the camera frame it is a rotation
        plus the translation that keeps the robot in view, a narrow valley for Adam's
        per-parameter steps. Measured from stage poses (600 steps): tilt error 1.54 -> 1.28
        degrees with the camera-frame correction, 1.54 -> 0.42 with this one (docs/nerf.md).
        """
        R0, t0 = self.T_cam_floor0[:3, :3], self.T_cam_floor0[:3, 3]
        turn = torch.cat(
            [self.tilt_free @ self.camera_delta[:2], torch.zeros_like(self.camera_delta[:1])]
        )
        R = R0 @ so3_exp(turn[None])[0]
        t = R0 @ self.camera_delta[2:] + t0
        return R, t

    def forward(self) -> tuple[Tensor, Tensor]:
        """Camera-to-robot rotations and camera centres of the constrained poses."""
        R_cf, t_cf = self.cam_floor()
        R_ax, t_ax = self._axis()
        spin = _rz(self.spin())
        R_cr = R_cf[None] @ spin @ R_ax[None]
        t_cr = (R_cf[None] @ spin @ t_ax[None, :, None]).squeeze(-1) + t_cf[None]
        R_rc = R_cr.transpose(1, 2)
        return R_rc, -(R_rc @ t_cr[:, :, None]).squeeze(-1)


MODELS: dict[str, type[PoseModel]] = {"off": PoseModel, "se3": SE3Poses, "plane": PlanePoses}


def _spin_basis(turned: npt.NDArray[np.float64], harmonics: int) -> npt.NDArray[np.float32]:
    """Shared heading corrections (N, 1 + 2 k) of unwrapped headings `turned` (N,), each of
    amplitude 1: a spin-rate error (linear in the heading, as far as the loop's closure
    sees it: 0.9 degrees over a turn on cam1 seed 3), and 1..k waves per turn."""
    span = max(float(np.ptp(turned)) / 2.0, 1e-9)
    columns = [(turned - (turned.max() + turned.min()) / 2.0) / span]
    for k in range(1, harmonics + 1):
        columns += [np.cos(k * turned), np.sin(k * turned)]
    return np.stack(columns, axis=1).astype(np.float32)


def _tilt_projection(R_cam_floor: npt.ArrayLike, held: npt.ArrayLike) -> Tensor:
    """The (2, 2) projection of a turn (about the floor frame's x, y) that leaves the floor
    normal unchanged along each orthonormal camera-frame direction in `held` (k, 3)."""
    P = np.eye(2)
    for p in np.asarray(held, dtype=np.float64).reshape(-1, 3):
        q = np.asarray(R_cam_floor, dtype=np.float64).T @ p
        # A turn w moves the normal (floor frame) by (w_y, -w_x, 0); along q that is
        # q_x w_y - q_y w_x, zero for w along (q_x, q_y).
        m = np.array([-q[1], q[0]])
        P -= np.outer(m, m) / max(float(m @ m), 1e-12)
    return torch.as_tensor(P, dtype=torch.float32)


def make_pose_model(
    mode: str,
    poses: Poses,
    anchor: int | None = None,
    held: npt.ArrayLike = (),
    harmonics: int = 0,
) -> PoseModel:
    """The pose model of refinement mode `mode` ("off", "se3" or "plane"); `anchor` is the
    view whose correction is held (the plane model: its spin angle), the heading's
    reference; `held` (camera-frame directions) where the plane model keeps the floor
    normal; `harmonics` how many shared heading waves it learns (`PlanePoses.spin`)."""
    if mode not in MODELS:
        raise ValueError(f"unknown pose refinement {mode!r}; modes: {', '.join(MODELS)}")
    if mode == "plane":
        return PlanePoses(poses, anchor, held, harmonics)
    if np.size(held) or harmonics:
        raise ValueError(
            f"a held floor normal and heading waves need the plane pose refinement, not {mode!r}"
        )
    return MODELS[mode](poses, anchor)
