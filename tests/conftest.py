"""Shared test set-up: a headless matplotlib and the default rig parameters."""

import sys

import matplotlib

# Before anything imports pyplot: tests never open windows.
matplotlib.use("Agg")

import pytest  # noqa: E402

from drake_flexloop.model.params import RigParams  # noqa: E402
from drake_flexloop.model.rig_loading import load_rig  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    """Close every matplotlib figure a test left open."""
    yield
    pyplot = sys.modules.get("matplotlib.pyplot")
    if pyplot is not None:
        pyplot.close("all")


@pytest.fixture(scope="session")
def rig_params() -> RigParams:
    """The rig of models/testbed.yaml (treat as read-only)."""
    return load_rig()
