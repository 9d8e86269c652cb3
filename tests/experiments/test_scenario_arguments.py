"""The Python API's argument errors name the argument: ``controller=`` of build_scenario and run_scenario, and
the run's bounded work (the logs' memory), refused before anything is built."""

from __future__ import annotations

import dataclasses
import time

import pytest
from pydrake.systems.primitives import ConstantVectorSource

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import MAX_LOG_BYTES, build_scenario, check_cost, log_bytes, run_scenario


@pytest.fixture(scope="module")
def sc():
    return load_scenario("x_translation_c050")


@pytest.mark.parametrize("controller, error, needles", [
    (42, TypeError, ("controller = 42 (int)", "neither a Drake System nor a callable")),
    ("pd", TypeError, ("controller = 'pd' (str)",)),
    (lambda scenario, rig: None, TypeError, ("controller = ", "returned None", "not a Drake System")),
    (lambda scenario, rig: [1, 2], TypeError, ("returned [1, 2] (list)",)),
    (ConstantVectorSource([0.0] * 6), ValueError, ("controller = ConstantVectorSource", "no output port 'tau'",
                                                   "y0")),
], ids=["int", "str", "callable-returns-None", "callable-returns-list", "system-without-tau"])
def test_build_scenario_names_the_controller_argument(sc, controller, error, needles):
    with pytest.raises(error) as err:
        build_scenario(sc, controller=controller, warm=False)
    for needle in needles:
        assert needle in str(err.value), (needle, str(err.value))


def test_run_scenario_names_the_controller_argument(sc):
    with pytest.raises(TypeError, match="controller = .* returned None"):
        run_scenario(sc, controller=lambda scenario, rig: None)


def test_a_log_beyond_the_memory_bound_is_refused_before_building(sc):
    tiny = dataclasses.replace(sc, log_period=1.0e-7)
    assert log_bytes(tiny) > MAX_LOG_BYTES > log_bytes(sc)
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=r"log_period = 1e-07 s over duration = 4 s .* GB; valid: at most 1 GB"):
        build_scenario(tiny, warm=False)
    assert time.monotonic() - t0 < 1.0
    check_cost(sc)  # the shipped run is within every bound
