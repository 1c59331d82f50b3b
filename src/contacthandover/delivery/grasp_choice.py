"""Choose the grasp for the delivery: re-order the best re-ranked grasps by what each one
allows the receiver to see and reach (ours+).

For each of the first ``top_k`` grasps of the re-ranked order, ``delivery_value(index)``
returns the best predicted delivery value that grasp allows (the caller predicts
``T_obj_gripper`` from the grasp pose relative to the object at rest and runs the
delivery-pose search without refinement: IK only, no physics), or None when no delivery pose is
IK-feasible. The grasps are then executed in the order of

    ``combined = weight_score * S + (1 - weight_score) * value``

(grasps without a feasible delivery after those with one, in their re-ranked order), followed
by the rest of the re-ranked order: the execution's fallback to the next grasp is kept.

With ``take_aware`` (the ``ours+take`` method) the caller adds to a grasp's delivery value
``weight_take`` times its predicted take: the share of the predicted contact cluster the
receiver's hand can cover at that grasp's best delivery pose, clear of the gripper
(`metrics.take` on the robot's own estimate of the object; 0 when no hand pose is valid).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from contacthandover.errors import InputError


@dataclass(frozen=True)
class GraspChoiceConfig:
    """``delivery_aware``: re-order the grasps by the delivery they allow (False: execute
    the re-ranked order as it is); ``top_k`` grasps evaluated for the delivery;
    ``weight_score`` the weight of the grasp confidence S against the delivery value (both
    in [0, 1]); ``max_ik_calls`` per grasp, and
    ``ik_restarts`` / ``ik_calls`` (PyBullet IK calls per solve) of each IK in this screening
    (the executed grasp's delivery is then planned with the full IK budget); ``take_aware``:
    add ``weight_take`` x the grasp's predicted take to its delivery value (module doc)."""

    delivery_aware: bool = False
    take_aware: bool = False
    weight_take: float = 1.0
    top_k: int = 8
    weight_score: float = 0.3
    max_ik_calls: int = 12
    ik_restarts: int = 0
    ik_calls: int = 10

    def __post_init__(self) -> None:
        if not 0.0 <= self.weight_score <= 1.0:
            raise InputError(
                f"grasp choice weight_score must be in [0, 1], got {self.weight_score}"
            )
        if not isinstance(self.take_aware, bool):
            raise InputError(
                f"grasp choice take_aware must be true or false, got {self.take_aware!r}"
            )
        if not (isinstance(self.weight_take, (int, float)) and 0.0 <= self.weight_take <= 10.0):
            raise InputError(
                f"grasp choice weight_take must be in [0, 10], got {self.weight_take!r}"
            )
        for name, low in (("top_k", 1), ("max_ik_calls", 1), ("ik_restarts", 0), ("ik_calls", 1)):
            if getattr(self, name) < low:
                raise InputError(f"grasp choice {name} must be >= {low}, got {getattr(self, name)}")


@dataclass(frozen=True)
class GraspChoice:
    """The execution order (indices into the candidates) and, per evaluated grasp, its record
    (index, S, delivery value or None, combined or None)."""

    order: list[int]
    evaluated: list[dict]

    def to_json(self) -> dict:
        return {"order_head": self.order[: len(self.evaluated)], "evaluated": self.evaluated}


def delivery_aware_order(
    ranked_order: Sequence[int],
    S: np.ndarray,
    delivery_value: Callable[[int], float | None],
    config: GraspChoiceConfig = GraspChoiceConfig(),
) -> GraspChoice:
    """Re-order ``ranked_order`` (candidate indices, best first) as the module docstring says;
    ``S`` (M,) grasp confidences indexed by candidate."""
    order = [int(i) for i in ranked_order]
    S = np.asarray(S, float).reshape(-1)
    if any(i < 0 or i >= len(S) for i in order):
        raise InputError(f"grasp order indexes outside 0..{len(S) - 1}")
    head, tail = order[: config.top_k], order[config.top_k :]
    records = []
    for rank, i in enumerate(head):
        value = delivery_value(i)
        combined = (
            None
            if value is None
            else config.weight_score * float(S[i]) + (1 - config.weight_score) * float(value)
        )
        records.append(
            {"index": i, "rank": rank, "S": float(S[i]), "value": value, "combined": combined}
        )
    feasible = sorted(
        (r for r in records if r["combined"] is not None), key=lambda r: (-r["combined"], r["rank"])
    )
    infeasible = [r for r in records if r["combined"] is None]
    return GraspChoice([r["index"] for r in feasible + infeasible] + tail, records)


__all__ = ["GraspChoiceConfig", "GraspChoice", "delivery_aware_order"]
