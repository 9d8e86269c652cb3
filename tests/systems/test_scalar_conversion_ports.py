"""A closed-loop diagram converted to AutoDiffXd keeps every subsystem's ports in the same order.

A converted diagram reconnects its subsystems by port index, so a system
whose float version declares its ports in another order than its
AutoDiffXd version (a compiled float path, say) would be wired wrongly
after ``ToAutoDiffXd``, and ``Linearize`` would linearise another loop.
"""

import pytest

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario


def _ports(system):
    return ([system.get_input_port(i).get_name() for i in range(system.num_input_ports())],
            [system.get_output_port(i).get_name() for i in range(system.num_output_ports())])


def _leaves(diagram):
    for s in diagram.GetSystems():
        if hasattr(s, "GetSystems"):
            yield from _leaves(s)
        else:
            yield s


@pytest.mark.parametrize("plant", ["design", "truth"])
def test_autodiff_subsystems_have_the_float_ports_in_order(plant):
    sc = apply_overrides(load_scenario("x_translation_c050"), plant=plant, sensors="ideal", noise=False)
    diagram = build_scenario(sc).diagram
    ad = diagram.ToAutoDiffXd()
    converted = list(_leaves(ad))
    assert len(converted) == len(list(_leaves(diagram)))
    for f, a in zip(_leaves(diagram), converted):
        assert f.get_name() == a.get_name()
        assert _ports(f) == _ports(a), f.get_name()
