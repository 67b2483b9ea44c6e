"""Shared fixtures. Optional system parts skip their tests locally; under CI
(ARTE_REQUIRE_OPTIONAL=1) a skip of such a test is turned into a failure."""

from __future__ import annotations

import os

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def require_or_skip(reason: str) -> None:
    """Skip (locally) or fail (when CI asks for every optional part) with `reason`."""
    if os.environ.get("ARTE_REQUIRE_OPTIONAL") == "1":
        pytest.fail(f"required optional part missing: {reason}")
    pytest.skip(reason)
