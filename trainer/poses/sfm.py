"""Structure from motion on the masked robot with pycolmap (COLMAP), intrinsics fixed.

Only features inside the (eroded) robot mask are extracted, so the reconstruction is the
robot's: its frame turns with the robot, and the camera appears to circle around it.
Pairs are matched sequentially (neighbouring frames) plus across spins (frames one full
turn apart, when the turn period is known), which closes the loop.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pycolmap

from nerfoot.geometry import Camera, disk
from nerfoot.geometry.types import Mat3

log = logging.getLogger(__name__)

IMAGE_NAME = "{:06d}.png"
MIN_FEATURES_PER_INLIER = 2
"""SfM is tried only with a median of this many features per frame for each inlier match
COLMAP's mapper wants of its first pair (`init_min_num_inliers`, 100): with fewer, no pair
has them, and the mapper relaxes until it registers a handful of frames or a wrong
model (simulated Husky captures at 92-104 features per frame: never on a circle;
docs/lab/2026-12-24-poses-sessions.md, "SfM's gate")."""

PROBE_FRAMES = 15
"""Frames, evenly spread, whose features decide the gate before all are extracted: on the
simulated captures, which all fail it, the full extraction was most of SfM's time."""


RANDOM_SEED = 0
"""COLMAP's RANSAC draws (two-view verification and the mapper's) are seeded, so one
capture reconstructs alike from run to run: unseeded, a painted box's 40 frames
registered all 40 in four runs of six and 3 in the other two
(docs/lab/2026-12-24-poses-sessions.md, "SfM's path end to end")."""


@dataclass(frozen=True)
class SfmResult:
    """Registered frames: `R[f]`, `t[f]` map SfM-world points into camera f (x_c = R x + t)."""

    R: dict[int, Mat3]
    t: dict[int, npt.NDArray[np.float64]]
    points: npt.NDArray[np.float64]
    """(M, 3) triangulated robot points in the SfM world frame."""

    @property
    def frames(self) -> list[int]:
        """Registered frame indices, in order."""
        return sorted(self.R)

    def center(self, frame: int) -> npt.NDArray[np.float64]:
        """Camera centre of `frame` in the SfM world frame."""
        out: npt.NDArray[np.float64] = -self.R[frame].T @ self.t[frame]
        return out


class SfmError(RuntimeError):
    """SfM cannot work on this capture (too few features); the message says why."""


def _camera_reader_options(camera: Camera, x0: int, y0: int) -> pycolmap.ImageReaderOptions:
    """Fixed intrinsics of the crop whose top-left pixel is (x0, y0) (COLMAP: corner origin)."""
    opts = pycolmap.ImageReaderOptions()
    cx, cy = camera.cx - x0 + 0.5, camera.cy - y0 + 0.5
    if camera.distorted:
        k1, k2, p1, p2, _ = camera.dist
        opts.camera_model = "OPENCV"
        params = [camera.fx, camera.fy, cx, cy, k1, k2, p1, p2]
    else:
        opts.camera_model = "PINHOLE"
        params = [camera.fx, camera.fy, cx, cy]
    opts.camera_params = ",".join(f"{p:.10g}" for p in params)
    return opts


def pair_list(frames: list[int], overlap: int, period: float | None) -> list[tuple[int, int]]:
    """Sequential pairs within `overlap` frames, plus pairs about one turn apart."""
    pairs: set[tuple[int, int]] = set()
    for a_idx, a in enumerate(frames):
        for b in frames[a_idx + 1 : a_idx + 1 + overlap]:
            pairs.add((a, b))
    if period and period > 2 * overlap:
        index = set(frames)
        for a in frames:
            for turns in (1, 2, 3):
                centre = round(a + turns * period)
                for b in range(centre - 1, centre + 2):
                    if b in index and b > a:
                        pairs.add((a, b))
    return sorted(pairs)


@dataclass(frozen=True)
class _Crop:
    """The box around the robot in every chosen frame (16 px margin): SfM sees only it."""

    x0: int
    y0: int
    window: tuple[slice, slice]


def _robot_crop(masks: npt.NDArray[np.bool_], chosen: list[int]) -> _Crop:
    """The crop covering the masks of frames `chosen`; `SfmError` when they are all empty."""
    ys, xs = np.nonzero(masks[chosen].any(axis=0))
    if len(xs) == 0:
        raise SfmError("the masks are empty")
    x0, y0 = max(0, int(xs.min()) - 16), max(0, int(ys.min()) - 16)
    return _Crop(x0, y0, (slice(y0, int(ys.max()) + 17), slice(x0, int(xs.max()) + 17)))


@dataclass(frozen=True)
class _Extractor:
    """SIFT extraction of cropped frames inside their eroded masks: the robot's features only."""

    frames: npt.NDArray[np.uint8]
    masks: npt.NDArray[np.bool_]
    camera: Camera
    images: Path
    mask_dir: Path
    crop: _Crop
    kernel: npt.NDArray[np.uint8]
    threads: int
    max_features: int

    def __call__(self, database: Path, subset: list[int]) -> list[int]:
        """SIFT features of the frames `subset` into `database`, the images numbered in the
        order of `subset`; keypoints per image."""
        names = self._write_images(subset)
        reader = _camera_reader_options(self.camera, self.crop.x0, self.crop.y0)
        reader.mask_path = self.mask_dir
        extraction = pycolmap.FeatureExtractionOptions()
        extraction.num_threads = self.threads
        extraction.use_gpu = False
        extraction.sift.max_num_features = self.max_features
        # The frames enter the database in order before extraction: left to the extraction,
        # they are numbered as its threads finish them, and the mapper's choices follow the
        # numbers (on 2 threads a painted box's poses differed in their last bits run to run).
        pycolmap.Database.open(database).close()
        pycolmap.import_images(
            database,
            self.images,
            camera_mode=pycolmap.CameraMode.SINGLE,
            image_names=names,
            options=reader,
        )
        pycolmap.extract_features(
            database,
            self.images,
            image_names=names,
            camera_mode=pycolmap.CameraMode.SINGLE,
            reader_options=reader,
            extraction_options=extraction,
            device=pycolmap.Device.cpu,
        )
        db = pycolmap.Database.open(database)
        try:
            return [db.num_keypoints_for_image(im.image_id) for im in db.read_all_images()]
        finally:
            db.close()

    def _write_images(self, subset: list[int]) -> list[str]:
        """Image names of `subset`, each crop and eroded mask written once (the probe's too)."""
        names = []
        for f in subset:
            name = IMAGE_NAME.format(f)
            if not (self.images / name).exists():
                cv2.imwrite(str(self.images / name), self.frames[f][self.crop.window])
                m = cv2.erode(self.masks[f][self.crop.window].astype(np.uint8) * 255, self.kernel)
                cv2.imwrite(str(self.mask_dir / f"{name}.png"), m)
            names.append(name)
        return names


def _check_features(counts: list[int], min_features: int) -> None:
    """`SfmError` when the probed frames' median keypoints fall under `min_features`."""
    median = float(np.median(counts)) if counts else 0.0
    if median < min_features:
        raise SfmError(
            f"too few features on the robot ({median:.0f} per frame, needs {min_features})"
        )


def _match_pairs(
    database: Path, pairs_file: Path, pairs: list[tuple[int, int]], threads: int
) -> None:
    """Write `pairs` to `pairs_file`, then match and verify them (RANSAC seeded) into `database`."""
    pairs_file.write_text(
        "".join(f"{IMAGE_NAME.format(a)} {IMAGE_NAME.format(b)}\n" for a, b in pairs)
    )
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = threads
    matching.use_gpu = False
    pairing = pycolmap.ImportedPairingOptions()
    pairing.match_list_path = pairs_file
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = RANDOM_SEED
    pycolmap.match_image_pairs(
        database,
        matching_options=matching,
        pairing_options=pairing,
        verification_options=verification,
        device=pycolmap.Device.cpu,
    )


def _largest_model(
    database: Path,
    images: Path,
    out: Path,
    options: pycolmap.IncrementalPipelineOptions,
    threads: int,
) -> pycolmap.Reconstruction | None:
    """The mapper's model with most frames (intrinsics fixed, draws seeded); None if none."""
    options.num_threads = threads
    options.ba_refine_focal_length = False
    options.ba_refine_principal_point = False
    options.ba_refine_extra_params = False
    options.multiple_models = False
    options.extract_colors = False
    options.random_seed = RANDOM_SEED
    out.mkdir()
    models = pycolmap.incremental_mapping(database, images, out, options)
    if not models:
        return None
    return max(models.values(), key=lambda r: r.num_reg_images())


def _result(recon: pycolmap.Reconstruction, n_chosen: int) -> SfmResult:
    """The registered frames' poses (images are named by frame) and the model's points."""
    R: dict[int, Mat3] = {}
    t: dict[int, npt.NDArray[np.float64]] = {}
    for image in recon.images.values():
        if not image.has_pose:
            continue
        pose = image.cam_from_world()
        # Back from the crop's camera to the full frame's: same pose, same camera centre.
        f = int(Path(image.name).stem)
        R[f] = np.asarray(pose.rotation.matrix(), dtype=np.float64)
        t[f] = np.asarray(pose.translation, dtype=np.float64)
    points = np.array([p.xyz for p in recon.points3D.values()], dtype=np.float64).reshape(-1, 3)
    log.info("sfm: %d of %d frames registered, %d points", len(R), n_chosen, len(points))
    return SfmResult(R=R, t=t, points=points)


def run_sfm(
    frames: npt.NDArray[np.uint8],
    masks: npt.NDArray[np.bool_],
    camera: Camera,
    scratch: Path,
    *,
    overlap: int = 8,
    period: float | None = None,
    max_features: int = 2048,
    threads: int = 2,
    erode_px: int = 3,
    min_features: int | None = None,
    use: Iterable[int] | None = None,
) -> SfmResult | None:
    """Reconstruct the robot from masked frames; None when COLMAP registers nothing.

    Frames are cropped to the region the robot covers (the crop's principal point is
    shifted accordingly), which makes feature extraction several times faster. Raises
    `SfmError` when the frames have too few features to be worth matching: a median under
    `min_features` per frame (None: `MIN_FEATURES_PER_INLIER` times the mapper's
    `init_min_num_inliers`), counted on `PROBE_FRAMES` of them.
    """
    # COLMAP logs every image at INFO on stderr; keep its warnings only.
    pycolmap.logging.minloglevel = 1
    work = scratch / "sfm"
    shutil.rmtree(work, ignore_errors=True)
    images, mask_dir = work / "images", work / "masks"
    images.mkdir(parents=True)
    mask_dir.mkdir()
    chosen = sorted(use) if use is not None else list(range(len(frames)))
    extract = _Extractor(
        frames=frames,
        masks=masks,
        camera=camera,
        images=images,
        mask_dir=mask_dir,
        crop=_robot_crop(masks, chosen),
        kernel=disk(erode_px),
        threads=threads,
        max_features=max_features,
    )
    options = pycolmap.IncrementalPipelineOptions()
    if min_features is None:
        min_features = MIN_FEATURES_PER_INLIER * options.mapper.init_min_num_inliers
    probe = chosen[:: max(1, len(chosen) // PROBE_FRAMES)]
    _check_features(extract(work / "probe.db", probe), min_features)
    database = work / "database.db"
    extract(database, chosen)
    _match_pairs(database, work / "pairs.txt", pair_list(chosen, overlap, period), threads)
    recon = _largest_model(database, images, work / "sparse", options, threads)
    return None if recon is None else _result(recon, len(chosen))
