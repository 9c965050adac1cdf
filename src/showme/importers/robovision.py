"""Import the Robovision multi-view stereo scenes into the SHOWMe layout.

A scene is a ring of 12 calibrated cameras around a static object: in the
layout it becomes a sequence of 12 frames, one per camera, with per-frame
intrinsics, the calibration as GT poses and the reference PMVS cloud as the
GT scan (``gt_mesh/ho/homesh.ply``). HALCON's ``extrinsics_cameraNN.txt`` is
a 3x4 ``world_from_cam`` matrix (row by row), the same convention as the
release's ``f_trans.txt``; this is checked on import by projecting the
reference cloud into every image and comparing each view's grey values with the
other views (multi-view photo-consistency; a wrong convention puts the cloud
outside the images, a wrong pose makes the views disagree).
"""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import numpy as np

from showme.data.layout import frame_id
from showme.data.meshes import load_geometry
from showme.data.writer import SequenceWriter
from showme.errors import ShowmeError
from showme.geometry.camera import Intrinsics, project
from showme.geometry.transforms import camera_center, invert, is_finite_transform, make_transform, transform_points
from showme.log import logger

_HALCON_VALUE = re.compile(r"^(\w+):\w+:\s*([-+\d.eE]+);", re.M)
SOURCE = "Robovision multi-view stereo benchmark (drewm1980/multi_view_stereo_benchmark_data, MIT), 2016"


def read_halcon_intrinsics(path: Path) -> Intrinsics:
    """HALCON 12 camera parameters: ``fx = Focus/Sx``, ``fy = Focus/Sy`` (pixels); distortion must be 0."""
    try:
        values = {m.group(1): float(m.group(2)) for m in _HALCON_VALUE.finditer(Path(path).read_text())}
    except (FileNotFoundError, UnicodeDecodeError):
        raise ShowmeError("cannot read HALCON intrinsics", path, "check the scene folder") from None
    try:
        fx, fy = values["Focus"] / values["Sx"], values["Focus"] / values["Sy"]
        intr = Intrinsics(fx, fy, values["Cx"], values["Cy"], int(values["ImageWidth"]), int(values["ImageHeight"]))
    except (KeyError, ZeroDivisionError):
        raise ShowmeError("HALCON intrinsics lack Focus/Sx/Sy/Cx/Cy/ImageWidth/ImageHeight", path,
                          "use the benchmark's intrinsics_cameraNN.txt") from None
    if any(abs(values.get(f"Poly{k}", 0.0)) > 0 for k in range(1, 6)) or abs(values.get("Kappa", 0.0)) > 0:
        raise ShowmeError("the camera has lens distortion; only undistorted images are supported", path,
                          "undistort the images first")
    return intr


def read_halcon_extrinsics(path: Path) -> np.ndarray:
    """The 3x4 matrix of ``extrinsics_cameraNN.txt`` as a 4x4 ``world_from_cam``."""
    try:
        v = np.array(Path(path).read_text().split(), dtype=np.float64)
    except (FileNotFoundError, ValueError, UnicodeDecodeError):
        raise ShowmeError("cannot read HALCON extrinsics (12 numbers)", path, "check the scene folder") from None
    if v.size != 12:
        raise ShowmeError(f"extrinsics have {v.size} numbers, expected 12", path, "check the file")
    T = make_transform(v.reshape(3, 4)[:, :3], v.reshape(3, 4)[:, 3])
    if not is_finite_transform(T, rigid=True, tol=1e-3):
        raise ShowmeError("extrinsics are not a rigid transform", path, "check the file")
    return T


def _sample_views(points, normals, intrinsics, cam_from_world, images, shift_px=0.0, min_cos=0.5):
    """Grey values ``VxN`` of ``points`` in each view (NaN where outside the image or facing away)."""
    out = np.full((len(images), len(points)), np.nan)
    for k, (intr, T, gray) in enumerate(zip(intrinsics, cam_from_world, images)):
        uv, z = project(intr.K, transform_points(T, points))
        px = np.round(uv + shift_px)
        to_cam = camera_center(T) - points
        facing = np.sum(to_cam * normals, axis=1) > min_cos * np.linalg.norm(to_cam, axis=1)
        ok = facing & (z > 0) & (px[:, 0] >= 0) & (px[:, 0] <= intr.width - 1) & (px[:, 1] >= 0) & (
            px[:, 1] <= intr.height - 1)
        px = px[ok].astype(int)
        out[k, ok] = gray[px[:, 1], px[:, 0]]
    return out


def projection_check(points: np.ndarray, normals: np.ndarray, intrinsics: list[Intrinsics],
                     cam_from_world: list[np.ndarray], images: list[np.ndarray], shift_px: float = 25.0) -> list[dict]:
    """Multi-view photo-consistency of a reference cloud under a calibration, per camera.

    For each camera: the fraction of ``points`` (``Nx3``, with outward
    ``normals``) that project inside its image, and the mean absolute
    difference between its grey value at each visible point and the median of
    the other cameras (``error``), next to the same with this camera's
    projections shifted by ``shift_px`` pixels (``shifted_error``, a chance
    baseline). A right calibration gives ``error`` well below ``shifted_error``.
    """
    base = _sample_views(points, normals, intrinsics, cam_from_world, images)
    out = []
    for k in range(len(images)):
        uv, z = project(intrinsics[k].K, transform_points(cam_from_world[k], points))
        inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= intrinsics[k].width - 1) & (uv[:, 1] >= 0) & (
            uv[:, 1] <= intrinsics[k].height - 1)
        others = np.delete(base, k, axis=0)
        enough = np.sum(~np.isnan(others), axis=0) >= 2
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ref = np.nanmedian(others, axis=0)
        shifted = _sample_views(points, normals, [intrinsics[k]], [cam_from_world[k]], [images[k]], shift_px)[0]
        ok = enough & ~np.isnan(base[k]) & ~np.isnan(shifted)
        err = float(np.mean(np.abs(base[k, ok] - ref[ok]))) if ok.sum() > 50 else float("nan")
        err_s = float(np.mean(np.abs(shifted[ok] - ref[ok]))) if ok.sum() > 50 else float("nan")
        out.append({"inside": float(inside.mean()), "error": err, "shifted_error": err_s,
                    "num_points": int(ok.sum())})
    return out


def check_passes(check: dict, min_inside: float = 0.9, min_ratio: float = 1.25) -> bool:
    """A camera's projection check passes when the cloud lands inside its image and is photo-consistent."""
    return bool(check["inside"] >= min_inside and np.isfinite(check["error"])
                and check["shifted_error"] >= min_ratio * check["error"])


def find_scenes(src: Path) -> list[Path]:
    """Scene folders under ``src`` (``src`` itself when it is one)."""
    src = Path(src)
    if not src.is_dir():
        raise ShowmeError("folder not found", src, "point at the robovision folder or one scene")
    if (src / "reference.ply").is_file() or list(src.glob("image_camera*.png")):
        return [src]
    scenes = sorted(p for p in src.iterdir() if p.is_dir() and list(p.glob("image_camera*.png")))
    if not scenes:
        raise ShowmeError("no scene folders with image_cameraNN.png inside", src,
                          "point at the robovision folder or one scene")
    return scenes


def import_scene(scene: Path, dst_root: Path, check_points: int = 5000, seed: int = 0) -> dict:
    """Import one scene as ``dst_root/<scene name>``; returns the projection check per frame.

    Raises ShowmeError (and writes nothing) when the reference cloud does not
    project consistently onto the images (a calibration convention or file mismatch).
    """
    from PIL import Image


    scene = Path(scene)
    cams = sorted(p.name[len("image_camera"):-len(".png")] for p in scene.glob("image_camera*.png"))
    if not cams:
        raise ShowmeError("no image_cameraNN.png", scene, "check the scene folder")
    ref = scene / "reference.ply"
    if not ref.is_file():
        raise ShowmeError("no reference.ply (the GT cloud)", scene, "check the scene folder")
    cloud = load_geometry(ref)
    if cloud.normals is None:
        raise ShowmeError("reference.ply has no normals", ref, "use the benchmark's reference.ply")
    idx = np.random.default_rng(seed).choice(len(cloud.vertices), min(check_points, len(cloud.vertices)),
                                             replace=False)

    intrinsics, poses, images = [], [], []
    for cam in cams:
        intr = read_halcon_intrinsics(scene / f"intrinsics_camera{cam}.txt")
        world_from_cam = read_halcon_extrinsics(scene / f"extrinsics_camera{cam}.txt")
        img_path = scene / f"image_camera{cam}.png"
        try:
            with Image.open(img_path) as im:
                im.load()
                gray = np.asarray(im.convert("L"))
        except OSError:
            raise ShowmeError("unreadable image", img_path, "re-download the scene") from None
        if gray.shape != (intr.height, intr.width):
            raise ShowmeError(f"image is {gray.shape[1]}x{gray.shape[0]}, calibration says {intr.width}x{intr.height}",
                              img_path, "use the undistorted images of the benchmark")
        intrinsics.append(intr)
        poses.append(invert(world_from_cam))
        images.append(gray)
    checks = projection_check(cloud.vertices[idx], cloud.normals[idx], intrinsics, poses,
                              [g.astype(np.float64) for g in images])
    for cam, chk in zip(cams, checks):
        if not check_passes(chk):
            raise ShowmeError(
                f"the reference cloud does not project onto camera {cam} (inside {chk['inside']:.0%}, "
                f"photo-consistency error {chk['error']:.2f} vs {chk['shifted_error']:.2f} when shifted)",
                scene / f"extrinsics_camera{cam}.txt", "check that the extrinsics are HALCON world_from_cam matrices")

    writer = SequenceWriter(dst_root / scene.name)
    per_frame_intr, out = {}, {}
    for k, cam in enumerate(cams):
        fid = frame_id(k)
        writer.write_rgb(fid, np.repeat(images[k][..., None], 3, axis=2))
        writer.write_pose(fid, poses[k])
        per_frame_intr[fid] = intrinsics[k]
        out[fid] = {"camera": cam, **checks[k]}
    writer.write_intrinsics(per_frame=per_frame_intr)
    ho = writer.path / "gt_mesh" / "ho" / "homesh.ply"
    ho.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(ref, ho)
    ratio = [c["shifted_error"] / c["error"] for c in checks]
    writer.write_meta({
        "source": SOURCE, "scene": scene.name, "kind": "multi-view static scene (12 cameras = 12 frames)",
        "gt_scan": "reference PMVS cloud from these images (a reference, not an independent scan)",
        "cameras": {fid: c["camera"] for fid, c in out.items()},
        "projection_check": {"min_inside": float(min(c["inside"] for c in checks)),
                             "min_error_ratio_vs_25px_shift": float(min(ratio))},
    })
    logger.info("imported %s: %d frames; reference cloud photo-consistent in every view (error ratio vs a "
                "25 px shift >= %.2f)", scene.name, len(cams), min(ratio))
    return out


def import_robovision(src: str | Path, dst: str | Path) -> dict[str, dict]:
    """Import every scene under ``src`` into ``dst``; returns scene -> per-frame projection check."""
    dst = Path(dst)
    dst.mkdir(parents=True, exist_ok=True)
    return {scene.name: import_scene(scene, dst) for scene in find_scenes(Path(src))}
