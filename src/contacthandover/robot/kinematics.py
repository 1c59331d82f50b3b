"""Forward kinematics of a robot description's IK chain, straight from its URDF (numpy only).

`KinematicChain.from_urdf` walks the URDF's joint tree from the root link to the end-effector
link: the moving joints on that path must be exactly the description's arm joints, in order;
fixed joints in between are folded into the joint origins. `forward` gives ``T_root_ee``
(the URDF root link's frame; `BaseDescription.T_base_root` places it on the base). An
independent check of a simulator's kinematics, and the kinematic test of a new robot record.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.errors import AssetError, InputError


def _origin(joint: ET.Element) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    o = joint.find("origin")
    if o is not None:
        T[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
        T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    return T


def _axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about the unit `axis` (3,) by `angle` (...) radians."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


@dataclass(frozen=True)
class KinematicChain:
    """``T_before`` (J + 1, 4, 4): the fixed transform in front of each moving joint (its
    origin, with any fixed joints before it) and, last, from the last joint to the ee link;
    ``axes`` (J, 3) unit joint axes in the joint frames; ``prismatic`` (J,) bool."""

    joints: tuple[str, ...]
    root_link: str
    ee_link: str
    T_before: np.ndarray
    axes: np.ndarray
    prismatic: np.ndarray

    @classmethod
    def from_urdf(cls, path: Path, joints: tuple[str, ...], ee_link: str) -> KinematicChain:
        try:
            root = ET.parse(path).getroot()
        except (ET.ParseError, OSError) as exc:
            raise AssetError(f"unreadable URDF {path}: {exc}") from exc
        by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
        links = {ln.get("name") for ln in root.findall("link")}
        if ee_link not in links:
            raise AssetError(f"{path}: no link {ee_link!r} (the end-effector link)")
        path_joints = []  # from the ee link up to the root
        link = ee_link
        while link in by_child:
            j = by_child[link]
            path_joints.append(j)
            link = j.find("parent").get("link")
        path_joints.reverse()
        moving = [j for j in path_joints if j.get("type") != "fixed"]
        names = tuple(j.get("name") for j in moving)
        if names != tuple(joints):
            raise InputError(
                f"{path}: the moving joints from {link} to {ee_link} are {', '.join(names)}; "
                f"the description names {', '.join(joints)}"
            )
        T_before, axes, prismatic = [], [], []
        acc = np.eye(4)
        for j in path_joints:
            acc = acc @ _origin(j)
            if j.get("type") == "fixed":
                continue
            if j.get("type") not in ("revolute", "continuous", "prismatic"):
                raise InputError(f"{path}: joint {j.get('name')} of type {j.get('type')}")
            T_before.append(acc)
            acc = np.eye(4)
            ax = j.find("axis")
            a = np.array([float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()])
            axes.append(a / np.linalg.norm(a))
            prismatic.append(j.get("type") == "prismatic")
        T_before.append(acc)
        return cls(names, link, ee_link, np.array(T_before), np.array(axes), np.array(prismatic))

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint frames (..., J, 4, 4) at each joint (after its origin, before its motion) and
        ``T_root_ee`` (..., 4, 4), root-link frame, for configurations (..., J) (m or rad)."""
        q = np.asarray(q, float)
        if q.shape[-1] != len(self.joints):
            raise InputError(f"a configuration needs {len(self.joints)} values, got {q.shape}")
        T = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4)).copy()
        joint_frames = []
        for k in range(len(self.joints)):
            T = T @ self.T_before[k]
            joint_frames.append(T)
            M = np.broadcast_to(np.eye(4), T.shape).copy()
            if self.prismatic[k]:
                M[..., :3, 3] = self.axes[k] * q[..., k : k + 1]
            else:
                M[..., :3, :3] = _axis_rotation(self.axes[k], q[..., k])
            T = T @ M
        return np.stack(joint_frames, axis=-3), T @ self.T_before[-1]

    def forward(self, q: np.ndarray) -> np.ndarray:
        """``T_root_ee`` (..., 4, 4) for configurations (..., J) (m or rad)."""
        return self.frames(q)[1]

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Geometric Jacobian (B, 6, J) of the ee origin (rows: linear m, angular rad, root
        frame) at configurations (B, J), and ``T_root_ee`` (B, 4, 4)."""
        frames, T = self.frames(q)
        a = np.einsum("bkij,kj->bki", frames[..., :3, :3], self.axes)  # (B, J, 3)
        r = T[:, None, :3, 3] - frames[..., :3, 3]
        pri = self.prismatic[None, :, None]
        lin = np.where(pri, a, np.cross(a, r))
        ang = np.where(pri, 0.0, a)
        J = np.concatenate([np.swapaxes(lin, 1, 2), np.swapaxes(ang, 1, 2)], axis=1)
        return np.ascontiguousarray(J), T  # C order: the solvers' sums run in one order

    def solve_ik(
        self,
        T_root_target: np.ndarray,
        q_seeds: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        iterations: int = 200,
        damping: float = 0.02,
        max_step: float = 0.2,
        tol_position_m: float = 1e-4,
        tol_angle_rad: float = 1e-3,
        weight_m_per_rad: float = 0.3,
        stop_at_first: bool = True,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Damped least-squares IK from K seeds towards each target (root frame), every step
        clamped into [lower, upper]: one target (4, 4) with seeds (K, J), or M targets
        (M, 4, 4) with seeds (M, K, J), all iterated at once. A seed stops once within the
        tolerances; with `stop_at_first` all seeds of its target stop then. Returns the final
        configurations ((K, J) or (M, K, J)), position errors (m) and angle errors (rad)
        ((K,) or (M, K))."""
        T_t = np.asarray(T_root_target, float)
        single = T_t.ndim == 2
        T_t = T_t.reshape(-1, 4, 4)
        M, n_j = T_t.shape[0], len(self.joints)
        seeds = np.asarray(q_seeds, float)
        if seeds.shape[-1] != n_j or (seeds.ndim != 2 if single else seeds.shape[:1] != (M,)):
            raise InputError(
                f"IK seeds must be (K, {n_j}) for one target or (M, K, {n_j}) for M targets; "
                f"got {seeds.shape} for {M} target(s)"
            )
        K = seeds.shape[-2]
        q = np.clip(seeds.reshape(M * K, n_j), lower, upper)
        T_rows = np.repeat(T_t, K, axis=0)
        group = np.repeat(np.arange(M), K)
        w = weight_m_per_rad
        active = np.ones(M * K, bool)
        for _ in range(iterations):
            idx = np.nonzero(active)[0]
            if idx.size == 0:
                break
            J, T = self.jacobian(q[idx])
            dp, dr = pose_errors(T_rows[idx], T)
            done = (np.linalg.norm(dp, axis=1) < tol_position_m) & (
                np.linalg.norm(dr, axis=1) < tol_angle_rad
            )
            active[idx[done]] = False
            if stop_at_first and done.any():
                active &= ~np.isin(group, group[idx[done]])
            keep = ~done & active[idx]
            if not keep.any():
                break
            Jw = J[keep].copy()
            Jw[:, 3:] *= w
            e = np.concatenate([dp[keep], w * dr[keep]], axis=1)
            A = Jw @ np.swapaxes(Jw, 1, 2) + damping**2 * np.eye(6)
            dq = np.einsum("bji,bj->bi", Jw, np.linalg.solve(A, e[..., None])[..., 0])
            scale = np.minimum(1.0, max_step / np.maximum(np.abs(dq).max(1), 1e-12))
            q[idx[keep]] = np.clip(q[idx[keep]] + dq * scale[:, None], lower, upper)
        dp, dr = pose_errors(T_rows, self.forward(q))
        e_p, e_r = np.linalg.norm(dp, axis=1), np.linalg.norm(dr, axis=1)
        if single:
            return q, e_p, e_r
        return q.reshape(M, K, n_j), e_p.reshape(M, K), e_r.reshape(M, K)


def pose_errors(T_target: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 3) position errors (m) and (B, 3) rotation vectors (rad) from poses T to targets."""
    dp = T_target[:, :3, 3] - T[:, :3, 3]
    return dp, _rotvec(T_target[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2))


def _rotvec(R: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors of rotations (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    flat = R.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(*R.shape[:-2], 3)
