"""Human "use" contact prediction on a 64^3 voxel grid: a small 3D conv encoder-decoder in
the style of ContactDB's VoxNet, and `ContactModel` to load the shipped weights and predict.

**Input** (5, 64, 64, 64) float32, built by `input_channels`: solid occupancy (0/1), the
voxel-centre coordinates normalised to [-1, 1] along x, y, z of the grid, and a constant
scale channel = grid edge length / `SCALE_REFERENCE_M` (so the network knows the object's
metric size: a 0.3 m edge gives 1.0).

**Network** (`VoxNet`, widths ``(c1, c2, c3, c4)``, default (16, 24, 48, 64): 486,994
parameters):

====================  =====================================  =========
stage                 layers                                 out shape
====================  =====================================  =========
stem                  conv3 stride 2, 5 -> c1                c1 x 32^3
down 1                conv3 c1 -> c2, GN, ReLU, maxpool 2    c2 x 16^3
down 2                conv3 c2 -> c3, GN, ReLU, maxpool 2    c3 x 8^3
down 3                conv3 c3 -> c4, GN, ReLU, maxpool 2    c4 x 4^3
bottleneck            conv3 c4 -> c4, GN, ReLU               c4 x 4^3
up 3                  upsample x2, concat down-3 features,   c3 x 8^3
                      conv3 -> c3
up 2                  upsample x2, concat down-2, conv3      c2 x 16^3
up 1                  upsample x2, concat down-1, conv3      c1 x 32^3
head                  upsample x2, concat the 5 inputs,      2 x 64^3
                      conv1 -> c1, ReLU, conv1 -> 2 logits
====================  =====================================  =========

(GN = GroupNorm; upsampling is nearest-neighbour; "down-k features" are the stage's
activations before pooling.) Logit 1 is "contact". The stride-2 stem and the 1x1 head keep
all 3x3x3 convolutions at 32^3 or coarser, which makes a forward+backward pass cheap enough
to train on two CPU cores (a 3x3x3 convolution at 64^3 cost ten times more in its backward
pass there); contact regions are hand-sized, several voxels across, so the 32^3 features
plus the full-resolution occupancy in the head lose little.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from contacthandover.errors import CheckpointError, InputError
from contacthandover.voxelgrid import RESOLUTION, GridFrame

log = logging.getLogger(__name__)

ARCH_NAME = "contacthandover-voxnet-unet"
ARCH_VERSION = 1
DEFAULT_WIDTHS = (16, 24, 48, 64)
IN_CHANNELS = 5
SCALE_REFERENCE_M = 0.3
CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
SPLITS = ("all", "heldout")


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    groups = 4 if c_out % 4 == 0 else 1
    return nn.Sequential(
        nn.Conv3d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.GroupNorm(groups, c_out),
        nn.ReLU(inplace=True),
    )


class VoxNet(nn.Module):
    """Encoder-decoder over (B, 5, 64, 64, 64) -> (B, 2, 64, 64, 64) logits (see module doc)."""

    def __init__(self, widths: tuple[int, int, int, int] = DEFAULT_WIDTHS) -> None:
        super().__init__()
        c1, c2, c3, c4 = (int(w) for w in widths)
        self.widths = (c1, c2, c3, c4)
        self.stem = _conv(IN_CHANNELS, c1, stride=2)
        self.down1 = _conv(c1, c2)
        self.down2 = _conv(c2, c3)
        self.down3 = _conv(c3, c4)
        self.bottleneck = _conv(c4, c4)
        self.up3 = _conv(c4 + c4, c3)
        self.up2 = _conv(c3 + c3, c2)
        self.up1 = _conv(c2 + c2, c1)
        self.head = nn.Sequential(
            nn.Conv3d(c1 + IN_CHANNELS, c1, 1),
            nn.ReLU(inplace=True),
            nn.Conv3d(c1, 2, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 5 or x.shape[1] != IN_CHANNELS or any(s % 16 for s in x.shape[2:]):
            raise InputError(
                f"VoxNet expects (B, {IN_CHANNELS}, D, H, W) with sides divisible by 16, got "
                f"{tuple(x.shape)}; build the input with input_channels()"
            )
        s0 = self.stem(x)  # c1 x 32^3
        d1 = self.down1(s0)  # c2 x 32^3
        d2 = self.down2(F.max_pool3d(d1, 2))  # c3 x 16^3
        d3 = self.down3(F.max_pool3d(d2, 2))  # c4 x 8^3
        b = self.bottleneck(F.max_pool3d(d3, 2))  # c4 x 4^3
        u = self.up3(torch.cat([_up(b), d3], 1))  # c3 x 8^3
        u = self.up2(torch.cat([_up(u), d2], 1))  # c2 x 16^3
        u = self.up1(torch.cat([_up(u), d1], 1))  # c1 x 32^3
        return self.head(torch.cat([_up(u), x], 1))  # 2 x 64^3


def _up(x: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, scale_factor=2, mode="nearest")


def parameter_count(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))


# ---------------------------------------------------------------------------------------
# Input


def check_occupancy(occupancy: Any, resolution: int = RESOLUTION) -> np.ndarray:
    """Validate an occupancy grid: (R, R, R) bool (or 0/1 integers), not empty."""
    occ = np.asarray(occupancy)
    if occ.shape != (resolution,) * 3:
        raise InputError(
            f"occupancy grid must have shape {(resolution,) * 3}, got {occ.shape}; give the "
            "64^3 solid grid of the object"
        )
    if occ.dtype != bool:
        if not np.issubdtype(occ.dtype, np.integer) or not np.isin(occ, (0, 1)).all():
            raise InputError(
                f"occupancy grid must be bool (or 0/1 integers), got dtype {occ.dtype}; "
                "threshold it first"
            )
        occ = occ.astype(bool)
    if not occ.any():
        raise InputError("occupancy grid is empty (no occupied voxel); nothing to predict on")
    return occ


_COORDS_CACHE: dict[int, np.ndarray] = {}


def _coords(resolution: int) -> np.ndarray:
    if resolution not in _COORDS_CACHE:
        r = (np.arange(resolution, dtype=np.float32) + 0.5) / resolution * 2.0 - 1.0
        _COORDS_CACHE[resolution] = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=0)
    return _COORDS_CACHE[resolution]


def input_channels(occupancy: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """(5, R, R, R) float32 network input: occupancy, x, y, z in [-1, 1], edge / 0.3 m."""
    occ = np.asarray(occupancy)
    res = occ.shape[0]
    if not np.isfinite(voxel_size_m) or voxel_size_m <= 0:
        raise InputError(f"voxel_size_m must be positive and finite, got {voxel_size_m}")
    out = np.empty((IN_CHANNELS, *occ.shape), dtype=np.float32)
    out[0] = occ
    out[1:4] = _coords(res)
    out[4] = res * float(voxel_size_m) / SCALE_REFERENCE_M
    return out


# ---------------------------------------------------------------------------------------
# Checkpoints


def checkpoint_path(split: str) -> Path:
    """The shipped checkpoint of a split ("all" or "heldout")."""
    if split not in SPLITS:
        raise InputError(f"unknown model split {split!r}; choose one of {', '.join(SPLITS)}")
    return CHECKPOINT_DIR / f"{split}.pt"


def save_checkpoint(path: Path, model: VoxNet, card: dict | None = None) -> None:
    """Weights + architecture description (+ the model card) in one torch file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    import json

    payload = {
        "arch": {"name": ARCH_NAME, "version": ARCH_VERSION, "widths": list(model.widths)},
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
        # plain JSON types only, so that torch.load(weights_only=True) accepts the file
        "card": json.loads(json.dumps(card or {}, default=_json_default)),
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def load_checkpoint(path: Path) -> tuple[VoxNet, dict]:
    """(model in eval mode, model card) from a checkpoint; `CheckpointError` if it is missing,
    corrupt or made for another architecture."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"contact-model checkpoint missing: {path}; train one with "
            "`contacthandover train-contacts` or reinstall the package"
        )
    import pickle

    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "Unsupported global" not in str(exc):
            raise CheckpointError(
                f"corrupt contact-model checkpoint {path} (not a torch file); delete it and "
                "retrain or reinstall"
            ) from exc
        raise CheckpointError(
            f"contact-model checkpoint {path} holds objects other than tensors and plain "
            "values (refused by torch.load(weights_only=True)); retrain or reinstall"
        ) from exc
    except Exception as exc:  # noqa: BLE001 - pickle/zip errors come in many types
        msg = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise CheckpointError(
            f"corrupt contact-model checkpoint {path} ({msg}); delete it and retrain or reinstall"
        ) from exc
    if not isinstance(payload, dict) or not {"arch", "state_dict"} <= set(payload):
        raise CheckpointError(
            f"{path} is not a contact-model checkpoint (no 'arch'/'state_dict' entries); "
            "give a file written by train-contacts"
        )
    arch = payload["arch"]
    if (
        not isinstance(arch, dict)
        or arch.get("name") != ARCH_NAME
        or arch.get("version") != ARCH_VERSION
    ):
        raise CheckpointError(
            f"{path} was made for another architecture ({arch!r}); this code needs "
            f"{ARCH_NAME} v{ARCH_VERSION}: retrain with train-contacts"
        )
    try:
        model = VoxNet(tuple(arch["widths"]))
        model.load_state_dict(payload["state_dict"], strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        first = str(exc).replace("\n", " ")[:160]
        raise CheckpointError(
            f"{path} does not match the architecture (widths {arch.get('widths')}): {first}; "
            "retrain with train-contacts"
        ) from exc
    model.eval()
    card = payload.get("card") or {}
    return model, dict(card)


# ---------------------------------------------------------------------------------------
# Prediction


@dataclass(frozen=True)
class SurfaceContacts:
    """Predicted contacts on the object's surface, world frame.

    ``points_world`` (N, 3) m, ``normals_world`` (N, 3) unit outward, ``prob_points`` (N,)
    contact probability, ``is_contact`` (N,) bool (``prob_points >= threshold``).
    """

    points_world: np.ndarray
    normals_world: np.ndarray
    prob_points: np.ndarray
    is_contact: np.ndarray
    threshold: float


def _grid_parts(grid: Any) -> tuple[np.ndarray, GridFrame]:
    """(occupancy, frame) from an ObjectGrid-like object or a (occupancy, frame) pair."""
    if isinstance(grid, tuple) and len(grid) == 2:
        occ, frame = grid
    else:
        occ = getattr(grid, "occupancy", None)
        if occ is None:
            occ = getattr(grid, "solid", None)
        frame = getattr(grid, "frame", None)
        if frame is None and hasattr(grid, "T_world_grid"):
            frame = GridFrame(np.asarray(grid.T_world_grid, float), float(grid.voxel_size_m))
    if occ is None or not isinstance(frame, GridFrame):
        raise InputError(
            "predict needs an occupancy grid with its frame (an ObjectGrid, or a pair "
            "(occupancy, GridFrame)); got " + type(grid).__name__
        )
    return check_occupancy(occ, frame.resolution), frame


def occupancy_normals(occupancy: np.ndarray, sigma_vox: float = 1.0) -> np.ndarray:
    """(R, R, R, 3) unit outward normals (grid axes) from the gradient of the smoothed
    occupancy; zero where the gradient vanishes."""
    from scipy.ndimage import gaussian_filter

    smooth = gaussian_filter(np.asarray(occupancy, np.float32), sigma_vox, mode="constant")
    g = np.stack(np.gradient(smooth), axis=-1)
    n = np.linalg.norm(g, axis=-1, keepdims=True)
    return np.where(n > 1e-8, -g / np.maximum(n, 1e-8), 0.0)


TTA_VIEWS = {
    1: ((0, False),),
    2: ((0, False), (2, False)),
    4: ((0, False), (1, False), (2, False), (3, False)),
    8: tuple((k, fl) for fl in (False, True) for k in range(4)),
}


class ContactModel:
    """A trained `VoxNet` with its model card; predicts contact probabilities on grids."""

    def __init__(self, net: VoxNet, card: dict | None = None, source: str = "") -> None:
        self.net = net.eval()
        self.card = dict(card or {})
        self.source = source

    @property
    def tta_views(self) -> int:
        """Test-time views averaged (the model card's ``tta_views``, else 1): quarter turns
        about the grid's z axis (2: 0 and 180 deg; 4: all four; 8: also mirrored)."""
        return int(self.card.get("tta_views", 1))

    @property
    def threshold(self) -> float:
        """Contact threshold on the probability: the model card's calibrated one, else 0.5."""
        return float(self.card.get("threshold", 0.5))

    @classmethod
    def from_pretrained(cls, split: str = "all") -> ContactModel:
        """The shipped model: ``split="all"`` (every object) or ``"heldout"`` (trained
        without mug, pan and wine_glass)."""
        return cls.from_checkpoint(checkpoint_path(split))

    @classmethod
    def from_checkpoint(cls, path: Path) -> ContactModel:
        net, card = load_checkpoint(path)
        return cls(net, card, str(path))

    @torch.no_grad()
    def predict_batch(self, occupancies: np.ndarray, voxel_sizes_m: np.ndarray) -> np.ndarray:
        """(B, R, R, R) bool grids + (B,) voxel sizes (m) -> (B, R, R, R) float32 contact
        probabilities (every voxel; meaningful on the surface)."""
        from contacthandover.voxelgrid import rot_flip, unrot_flip

        views = TTA_VIEWS[self.tta_views]
        out = []
        for occ, size in zip(occupancies, voxel_sizes_m, strict=True):
            x = np.stack([input_channels(rot_flip(occ, k, fl), size) for k, fl in views])
            prob = torch.softmax(self.net(torch.from_numpy(x)), dim=1)[:, 1].numpy()
            out.append(
                np.mean([unrot_flip(p, k, fl) for p, (k, fl) in zip(prob, views, strict=True)], 0)
            )
        return np.stack(out).astype(np.float32)

    def predict(self, grid: Any) -> np.ndarray:
        """(R, R, R) float32 contact probability of every voxel of ``grid`` (an ObjectGrid
        with ``occupancy`` and ``frame``/``T_world_grid``+``voxel_size_m``, or a pair
        ``(occupancy, GridFrame)``)."""
        occ, frame = _grid_parts(grid)
        return self.predict_batch(occ[None], np.array([frame.voxel_size_m]))[0]

    def surface_contacts(
        self, grid: Any, prob: np.ndarray | None = None, threshold: float | None = None
    ) -> SurfaceContacts:
        """Contact probability at the grid's surface points, in the grid's parent frame
        (world for perception grids).

        Uses the grid's own surface points and normals when it carries them
        (``surface_points_world``/``surface_normals_world`` or ``points_world``/
        ``normals_world``), else the centres of its surface voxels with normals from the
        occupancy gradient. ``prob`` is the `predict` output when already computed;
        ``threshold`` defaults to the model card's calibrated one (else 0.5).
        """
        if threshold is None:
            threshold = self.threshold
        from contacthandover.voxelgrid import surface_of

        occ, frame = _grid_parts(grid)
        if prob is None:
            prob = self.predict((occ, frame))
        pts = normals = None
        for p_name, n_name in (
            ("surface_points_world", "surface_normals_world"),
            ("points_world", "normals_world"),
        ):
            if getattr(grid, p_name, None) is not None and getattr(grid, n_name, None) is not None:
                pts = np.asarray(getattr(grid, p_name), float).reshape(-1, 3)
                normals = np.asarray(getattr(grid, n_name), float).reshape(-1, 3)
                break
        if pts is not None and len(pts) and len(pts) == len(normals):
            ijk = np.clip(frame.points_to_indices(pts), 0, frame.resolution - 1)
        else:
            surface = getattr(grid, "surface", None)
            surface = surface_of(occ) if surface is None else np.asarray(surface, bool)
            ijk = np.argwhere(surface)
            pts = frame.indices_to_points(ijk)
            n_grid = occupancy_normals(occ)[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
            normals = n_grid @ frame.T_frame_grid[:3, :3].T
        p = prob[ijk[:, 0], ijk[:, 1], ijk[:, 2]].astype(np.float32)
        return SurfaceContacts(pts, normals, p, p >= threshold, float(threshold))
