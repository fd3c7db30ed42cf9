"""The estimators in the linear closed loop (examples/estimators_in_the_loop.py): the
attitude loops do not see the complementary filter; as its bandwidth goes to zero it
becomes the integrated gyro and the position loops get today's margins back; a
bandwidth near the position loop's crossover destabilises it."""

import importlib.util
from pathlib import Path

import pytest

from qarm_ctrl.analysis.margins import allmargin
from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.sensing import ComplementaryFilter, PositionKalmanFilter

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "estimators_in_the_loop.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("estimators_in_the_loop", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_estimators_in_the_loop(example):
    p = QuadArmParams()
    ctrl = paper_controller(p, gains_preset("paper-hover"), variant="dob")
    kf = PositionKalmanFilter(g=p.g)

    def disk(point, cf=None, kf=None):
        L = (example.ideal_loop_transfer(ctrl, point) if cf is None and kf is None
             else example.loop_transfer_with_estimators(ctrl, point, cf, kf))
        m = allmargin(L)
        return m.disk_margin if m.stable else 0.0

    default = ComplementaryFilter(g=p.g)
    # the attitude loop crosses over far above the filter: the gyro passes (2 %)
    assert disk("tau_y", default, kf) == pytest.approx(disk("tau_y"), rel=2e-2)
    # omega_c -> 0: the integrated gyro, i.e. the true angle (1 %)
    slow = ComplementaryFilter(tilt_bandwidth=1e-3, yaw_bandwidth=1e-3, g=p.g)
    assert disk("ay", slow) == pytest.approx(disk("ay"), rel=1e-2)
    # near the position loop's crossover the accelerometer's blindness destabilises it
    assert disk("ay", ComplementaryFilter(tilt_bandwidth=2.0, g=p.g), kf) == 0.0
