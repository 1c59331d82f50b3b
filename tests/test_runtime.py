import numpy as np
import pytest
import torch

from contacthandover.errors import InputError
from contacthandover.runtime import seed_everything


def test_same_seed_same_numbers():
    a = seed_everything(3)
    x = (a.random(3), np.random.rand(), torch.rand(2))  # noqa: NPY002
    b = seed_everything(3)
    y = (b.random(3), np.random.rand(), torch.rand(2))  # noqa: NPY002
    assert np.array_equal(x[0], y[0]) and x[1] == y[1] and torch.equal(x[2], y[2])
    c = seed_everything(4)
    assert not np.array_equal(c.random(3), x[0])


@pytest.mark.parametrize("bad", ["3", 1.5, None, True])
def test_seed_must_be_integer(bad):
    with pytest.raises(InputError, match="seed must be an integer"):
        seed_everything(bad)
