"""The generated, compiled kernel against a fresh symbolic derivation.

Kane's method is re-run with sympy and its mass matrix and forcing are evaluated
by sympy's own lambdify; the committed, numba-compiled ``_kane_code`` must agree
at random states, inputs and parameters to round-off (1e-12 relative).
"""

import numpy as np
import pytest
import sympy as sp

from qarm_ctrl import QuadArmParams
from qarm_ctrl.model import derivation
from qarm_ctrl.model.coupled import INPUT_NAMES, STATE_NAMES, mass_matrix_forcing


def test_symbol_orders_match_the_plant_and_the_params():
    assert derivation.STATE_NAMES == STATE_NAMES
    assert derivation.INPUT_NAMES == INPUT_NAMES
    assert derivation.PARAM_NAMES == QuadArmParams.KERNEL_FIELDS + QuadArmParams.KERNEL_EXTRA


@pytest.fixture(scope="module")
def symbolic():
    eqs = derivation.derive_equations()
    args = (*eqs.states, *eqs.inputs, *eqs.params)
    return (sp.lambdify(args, eqs.mass_matrix, "numpy"),
            sp.lambdify(args, eqs.forcing, "numpy"))


def test_generated_kernel_equals_fresh_derivation(symbolic):
    M_sym, F_sym = symbolic
    rng = np.random.default_rng(1)
    for _ in range(25):
        state = rng.uniform(-2, 2, 14)
        inputs = rng.uniform(-5, 5, 8)
        params = QuadArmParams(m_q=rng.uniform(0.5, 3), m_2=rng.uniform(0.05, 1),
                               L_1=rng.uniform(0.01, 0.2), L_2=rng.uniform(0.1, 1),
                               I_x2=1e-5, I_y2=(i2 := rng.uniform(1e-3, 1e-2)), I_z2=i2 - 5e-6)
        for payload in (0.0, rng.uniform(0.01, 1.0)):   # with a payload: its own branch
            M, F = mass_matrix_forcing(state, inputs, params, payload=payload)
            p = params.as_array()
            p[-1] = payload
            args = (*state, *inputs, *p)
            np.testing.assert_allclose(M, M_sym(*args), rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(F, F_sym(*args).ravel(), rtol=1e-12, atol=1e-12)


def test_committed_sources_are_what_the_generator_writes():
    """Catches a hand edit of a generated file or a stale one after a derivation change."""
    assert derivation.GENERATED_PATH.read_text() == derivation.generate_module_source()
    assert derivation.JACOBIAN_PATH.read_text() == derivation.generate_jacobian_source()
