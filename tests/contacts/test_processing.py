"""ContactDB processing (sigmoid min->0.05, max->0.95, threshold 0.4) vs hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.contacts.data import contactdb_sigmoid, values_to_labels
from contacthandover.errors import InputError


def test_sigmoid_hits_its_anchor_points_and_hand_values():
    values = np.array([0.0, 0.2, 0.3, 0.37, 0.38, 0.4, 0.6])
    out = contactdb_sigmoid(values)
    assert np.isnan(out[0])  # unobserved
    # k = 2 * ln(0.95 / 0.05) / (0.6 - 0.2) = 14.7222, mu = 0.4 (hand computed)
    expected = {1: 0.05, 2: 0.186606, 3: 0.391340, 4: 0.426918, 5: 0.5, 6: 0.95}
    for i, e in expected.items():
        assert out[i] == pytest.approx(e, abs=1e-5)


def test_labels_threshold_at_0_4_and_unobserved_is_ignore():
    labels = values_to_labels(np.array([0.0, 0.2, 0.3, 0.37, 0.38, 0.4, 0.6]))
    assert labels.dtype == np.uint8
    assert labels.tolist() == [2, 0, 0, 0, 1, 1, 1]


def test_processing_is_per_map_min_max():
    # The same raw value is contact in one map and not in another: the range is per map.
    assert values_to_labels(np.array([0.1, 0.5, 0.9]))[1] == 1
    assert values_to_labels(np.array([0.5, 0.9, 1.0]))[0] == 0


@pytest.mark.parametrize("values", [np.zeros(5), np.array([0.0, 0.3, 0.3])])
def test_degenerate_maps_are_errors(values):
    with pytest.raises(InputError):
        contactdb_sigmoid(values)
