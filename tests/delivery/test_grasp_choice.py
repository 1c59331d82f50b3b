"""Delivery-aware grasp choice: re-ordering by S and the delivery value, fallback kept."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.delivery.grasp_choice import GraspChoiceConfig, delivery_aware_order
from contacthandover.errors import InputError


def test_best_combination_first_and_the_rest_kept_as_fallback():
    S = np.array([0.9, 0.8, 0.7, 0.6, 0.5])
    values = {0: 0.1, 1: None, 2: 0.9, 3: 0.5}
    calls = []

    def value(i):
        calls.append(i)
        return values[i]

    choice = delivery_aware_order([0, 1, 2, 3, 4], S, value, GraspChoiceConfig(top_k=4))
    # combined = 0.3 S + 0.7 v: 0 -> 0.34, 2 -> 0.84, 3 -> 0.53; 1 has no feasible delivery
    assert choice.order == [2, 3, 0, 1, 4]
    assert calls == [0, 1, 2, 3]  # only the top-k are evaluated
    rec = {r["index"]: r for r in choice.evaluated}
    assert rec[2]["combined"] == pytest.approx(0.3 * 0.7 + 0.7 * 0.9)
    assert rec[1]["combined"] is None and rec[1]["value"] is None


def test_weight_one_keeps_the_ranking_by_S():
    S = np.array([0.2, 0.9, 0.5])
    choice = delivery_aware_order(
        [1, 2, 0], S, lambda i: 1.0 - S[i], GraspChoiceConfig(weight_score=1.0)
    )
    assert choice.order == [1, 2, 0]


def test_bad_input():
    with pytest.raises(InputError):
        delivery_aware_order([0, 5], np.ones(2), lambda i: 0.0)
    with pytest.raises(InputError):
        GraspChoiceConfig(top_k=0)
    with pytest.raises(InputError, match="take_aware"):
        GraspChoiceConfig(take_aware="yes")
    with pytest.raises(InputError, match="weight_take"):
        GraspChoiceConfig(weight_take=-0.5)


def test_take_aware_choice_needs_the_predicted_take():
    from contacthandover.delivery.receiver_plan import ReceiverPlanConfig, choose_grasp

    cfg = ReceiverPlanConfig(grasp=GraspChoiceConfig(delivery_aware=True, take_aware=True))
    with pytest.raises(InputError, match="take_value"):
        choose_grasp(None, None, np.eye(4), np.eye(4)[None], [0.05], [0], [0.9], None, cfg)
