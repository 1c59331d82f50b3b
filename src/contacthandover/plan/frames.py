"""A robot's RGB-D frames: the record, its two file formats and their checks.

Formats (`load_frames` reads either; `perceive` writes the first):

* ``DIR/frames.npz``: the N frames fused into the object grid, all of one size:
  ``depth_m`` (N, H, W) float metres along the optical axis (0, NaN or inf: no reading),
  ``K`` (N, 3, 3) or (3, 3) pixels, ``T_world_camera`` (N, 4, 4) (OpenCV axes: x right,
  y down, z forward; world z up), ``object_mask`` (N, H, W) bool (the object's pixels, from
  the robot's segmenter), optional ``rgb`` (N, H, W, 3) uint8; optionally the grasp frame
  (the view whose cloud the grasp net sees, e.g. the head camera; default the last fused
  frame) under the same names with a ``grasp_`` prefix (``grasp_depth_m`` (H', W'), ...);
  optional ``workspace_lo_world`` / ``workspace_hi_world`` (3,) metres, the box the grasp
  cloud is cropped to (the table top and the object; default no crop).
* a folder of ``frame_<i>.json`` (``K``, ``T_world_camera``, ``depth_scale_m``: metres per
  depth unit, e.g. 0.001 for millimetre PNGs) with ``frame_<i>_depth.png`` (16-bit),
  ``frame_<i>_mask.png`` (non-zero: object) and optionally ``frame_<i>_rgb.png``; the
  grasp frame likewise as ``grasp.json`` / ``grasp_depth.png`` / ``grasp_mask.png``; the
  optional ``frames.json`` holds the workspace.

Every check raises `InputError` with one line naming the frame and the fix.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError

OBJECT_ID = 1  # the object mask's label in the views handed to the stages
MAX_DEPTH_M = 20.0  # a depth median above this is not metres (millimetres: ~500-2000)


@dataclass(frozen=True)
class Frame:
    """One RGB-D frame: ``depth_m`` (H, W) float metres, ``K`` (3, 3), ``T_world_camera``
    (4, 4) OpenCV axes, ``object_mask`` (H, W) bool, ``rgb`` (H, W, 3) uint8 or None."""

    depth_m: np.ndarray
    K: np.ndarray
    T_world_camera: np.ndarray
    object_mask: np.ndarray
    rgb: np.ndarray | None = None


@dataclass(frozen=True)
class Frames:
    """Checked frames: ``frames`` fused into the grid, ``grasp`` the grasp net's view."""

    frames: tuple[Frame, ...]
    grasp: Frame
    workspace_lo_world: np.ndarray | None = None
    workspace_hi_world: np.ndarray | None = None


def check_frame(i: int | str, f: Frame) -> Frame:
    """`f` with float arrays, or `InputError` naming frame `i`."""
    if f.K is None:
        raise InputError(f"frame {i}: missing intrinsics K (3x3 pixels)")
    if f.T_world_camera is None:
        raise InputError(f"frame {i}: missing camera pose T_world_camera (4x4)")
    depth = np.asarray(f.depth_m)
    if depth.ndim != 2 or depth.size == 0:
        raise InputError(f"frame {i}: depth must be an (H, W) image, got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise InputError(
            f"frame {i}: depth is {depth.dtype} integers, not float metres; a millimetre "
            "image needs depth_m = depth / 1000.0 (or depth_scale_m 0.001 beside a PNG)"
        )
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        raise InputError(f"frame {i}: no valid depth pixel (all 0, NaN or inf)")
    median = float(np.median(depth[valid]))
    if median > MAX_DEPTH_M:
        raise InputError(
            f"frame {i}: median depth {median:.0f}, not metres (millimetres?); "
            "divide by 1000 (or set depth_scale_m 0.001)"
        )
    K = np.asarray(f.K, float)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"frame {i}: intrinsics K must be a finite 3x3 with fx, fy > 0")
    T = np.asarray(f.T_world_camera, float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"frame {i}: T_world_camera must be a finite 4x4 pose")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise InputError(f"frame {i}: T_world_camera's rotation is not a rotation matrix")
    mask = np.asarray(f.object_mask)
    if mask.shape != depth.shape:
        raise InputError(
            f"frame {i}: object_mask {mask.shape} does not match the depth image {depth.shape}"
        )
    rgb = None if f.rgb is None else np.asarray(f.rgb)
    if rgb is not None and rgb.shape != (*depth.shape, 3):
        raise InputError(f"frame {i}: rgb {rgb.shape} does not match the depth {depth.shape}")
    return Frame(depth.astype(float), K, T, mask.astype(bool), rgb)


def check_frames(
    frames: Sequence[Frame],
    grasp: Frame | None = None,
    workspace_lo_world=None,
    workspace_hi_world=None,
) -> Frames:
    """The checked `Frames`: every frame valid (`check_frame`), the fused ones all of one
    size and at least one showing the object; ``grasp`` (default the last fused frame)
    valid and showing the object."""
    frames = [check_frame(i, f) for i, f in enumerate(frames)]
    if not frames:
        raise InputError("no frames given; give at least one RGB-D frame")
    size = frames[0].depth_m.shape
    for i, f in enumerate(frames):
        if f.depth_m.shape != size:
            raise InputError(
                f"frames of different sizes: frame {i} is {f.depth_m.shape[1]}x"
                f"{f.depth_m.shape[0]}, frame 0 is {size[1]}x{size[0]}; give one camera size"
            )
    if not any(f.object_mask.any() for f in frames):
        raise InputError("no fused frame shows the object (every object_mask is empty)")
    grasp = frames[-1] if grasp is None else check_frame("grasp", grasp)
    if not grasp.object_mask.any():
        raise InputError("the grasp frame does not show the object (its object_mask is empty)")
    box = check_workspace(workspace_lo_world, workspace_hi_world)
    return Frames(tuple(frames), grasp, box[0], box[1])


def check_workspace(lo_world, hi_world) -> tuple[np.ndarray | None, np.ndarray | None]:
    """A workspace box given by its lower and upper corners (3,) metres, world, both or
    neither (None): the corners as arrays, or a one-line `InputError`."""
    if (lo_world is None) != (hi_world is None):
        raise InputError("give both workspace_lo_world and workspace_hi_world, or neither")
    if lo_world is None:
        return None, None
    lo, hi = (np.asarray(b, float).reshape(3) for b in (lo_world, hi_world))
    if not (lo < hi).all():
        raise InputError("workspace_lo_world must be below workspace_hi_world on every axis")
    return lo, hi


def rgbd_views(frames) -> list:
    """`camera_model.RGBDView`s of checked `Frame`s: the object mask as segmentation
    `OBJECT_ID` (else -1), no reading as inf depth, black rgb when none is given."""
    from contacthandover.camera_model import PinholeCamera, RGBDView

    out = []
    for f in frames:
        h, w = f.depth_m.shape
        rgb = f.rgb if f.rgb is not None else np.zeros((h, w, 3), np.uint8)
        seg = np.where(f.object_mask, OBJECT_ID, -1).astype(np.int32)
        depth = np.where(np.isfinite(f.depth_m) & (f.depth_m > 0), f.depth_m, np.inf)
        out.append(RGBDView(rgb, depth, seg, PinholeCamera(f.K, w, h, f.T_world_camera)))
    return out


FIELDS = ("depth_m", "K", "T_world_camera", "object_mask", "rgb")


def frames_arrays(views, object_id: int, grasp_view=None, workspace=None) -> dict[str, np.ndarray]:
    """The ``frames.npz`` arrays of `camera_model.RGBDView`s (segmentation == `object_id`
    is the object mask) and of the grasp view (one more, or None); ``workspace`` a
    `perception.pointcloud.WorkspaceBox` or None."""

    def arrays(v) -> dict[str, np.ndarray]:
        return {
            "depth_m": np.asarray(v.depth_m, np.float32),
            "K": np.asarray(v.camera.K, float),
            "T_world_camera": np.asarray(v.camera.T_world_camera, float),
            "object_mask": np.asarray(v.segmentation) == object_id,
            "rgb": np.asarray(v.rgb, np.uint8)[..., :3],
        }

    each = [arrays(v) for v in views]
    out = {k: np.stack([a[k] for a in each]) for k in FIELDS}
    if grasp_view is not None:
        out.update({f"grasp_{k}": v for k, v in arrays(grasp_view).items()})
    if workspace is not None:
        out["workspace_lo_world"] = np.asarray(workspace.lo_world, float)
        out["workspace_hi_world"] = np.asarray(workspace.hi_world, float)
    return out


def load_frames(path: Path | str) -> Frames:
    """`Frames` from ``frames.npz`` (a file, or a folder holding one) or from a folder of
    ``frame_<i>.json`` + PNGs (module docstring); `InputError` naming what is wrong."""
    path = Path(path)
    if path.is_dir() and (path / "frames.npz").is_file():
        path = path / "frames.npz"
    if path.is_file():
        return _load_npz(path)
    if path.is_dir():
        return _load_folder(path)
    raise InputError(f"--frames {path}: no such file or folder")


def _load_npz(path: Path) -> Frames:
    try:
        z = dict(np.load(path, allow_pickle=False))
    except Exception as exc:  # noqa: BLE001 - zip, pickle and format errors alike
        raise InputError(f"--frames {path}: not a readable npz ({exc})") from None
    for key in ("depth_m", "object_mask"):
        if key not in z:
            raise InputError(f"--frames {path}: no '{key}' array (see the frames format)")
    if "K" not in z:
        raise InputError(f"--frames {path}: missing intrinsics: no 'K' array (3x3 or N x 3x3)")
    if "T_world_camera" not in z:
        raise InputError(f"--frames {path}: no 'T_world_camera' array (N x 4x4)")
    depth = z["depth_m"]
    if depth.ndim == 2:
        depth = depth[None]
    n = len(depth)
    K = z["K"] if z["K"].ndim == 3 else np.repeat(z["K"][None], n, 0)
    T, mask = z["T_world_camera"].reshape(-1, 4, 4), z["object_mask"].reshape(depth.shape)
    if len(K) != n or len(T) != n:
        raise InputError(f"--frames {path}: {n} depth images but {len(K)} K and {len(T)} poses")
    rgb = z.get("rgb")
    frames = [
        Frame(depth[i], K[i], T[i], mask[i], None if rgb is None else rgb[i]) for i in range(n)
    ]
    grasp = None
    if "grasp_depth_m" in z:
        if "grasp_K" not in z:
            raise InputError(
                f"--frames {path}: missing intrinsics of the grasp frame: no 'grasp_K'"
            )
        grasp = Frame(
            z["grasp_depth_m"],
            z["grasp_K"],
            z.get("grasp_T_world_camera"),
            z.get("grasp_object_mask", np.zeros(0, bool)),
            z.get("grasp_rgb"),
        )
    return check_frames(
        frames,
        grasp,
        z.get("workspace_lo_world"),
        z.get("workspace_hi_world"),
    )


def _read_png(path: Path) -> np.ndarray:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return np.asarray(im)
    except Exception as exc:  # noqa: BLE001 - PIL raises many types
        raise InputError(f"{path}: not a readable PNG ({exc})") from None


def _png_frame(folder: Path, stem: str) -> Frame:
    """One frame of the folder format: ``<stem>.json`` and its PNGs."""
    meta_path = folder / f"{stem}.json"
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{meta_path}: not readable JSON ({exc})") from None
    if "K" not in meta:
        raise InputError(f"{meta_path}: missing intrinsics 'K' (3x3 pixels)")
    for suffix in ("depth", "mask"):
        if not (folder / f"{stem}_{suffix}.png").is_file():
            raise InputError(f"--frames {folder}: {stem}_{suffix}.png is missing")
    raw = _read_png(folder / f"{stem}_depth.png")
    scale = meta.get("depth_scale_m")
    if scale is None and not np.issubdtype(raw.dtype, np.floating):
        raise InputError(
            f"{meta_path}: depth PNG of {raw.dtype} units without 'depth_scale_m' "
            "(metres per unit: 0.001 for millimetres)"
        )
    depth = raw.astype(float) * float(scale if scale is not None else 1.0)
    rgb_path = folder / f"{stem}_rgb.png"
    return Frame(
        depth,
        meta["K"],
        meta.get("T_world_camera"),
        _read_png(folder / f"{stem}_mask.png") > 0,
        _read_png(rgb_path)[..., :3] if rgb_path.is_file() else None,
    )


def _load_folder(folder: Path) -> Frames:
    metas = sorted(folder.glob("frame_*.json"), key=lambda p: int(p.stem.split("_")[1]))
    if not metas:
        raise InputError(f"--frames {folder}: no frames.npz and no frame_<i>.json files")
    frames = [_png_frame(folder, p.stem) for p in metas]
    grasp = _png_frame(folder, "grasp") if (folder / "grasp.json").is_file() else None
    extra = {}
    if (folder / "frames.json").is_file():
        extra = json.loads((folder / "frames.json").read_text())
    return check_frames(
        frames, grasp, extra.get("workspace_lo_world"), extra.get("workspace_hi_world")
    )
