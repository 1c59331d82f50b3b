"""A receiver built from Winter's ratios (no simulator needed)."""

from __future__ import annotations

import pytest
from winter_receiver import winter_human

from contacthandover.human_model import HumanModel


@pytest.fixture
def human() -> HumanModel:
    return winter_human()


@pytest.fixture
def make_human():
    """The `winter_human` factory, for tests that vary the body."""
    return winter_human
