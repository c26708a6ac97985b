"""How the compiled closed loop is chained and integrated (not an independent check of the physics).

- the ``compiled`` engine (``mapaccum`` over the generated blocks) equals the ``python``
  engine (a Python loop over the same compiled single steps) in both modes: the blocks,
  stage times and control periods are wired right;
- RK4 at h = 0.1 ms over the 2 s study equals CVODES on an ODE built from the derive
  stage's own laws (``derive.closed_loop.control_law``): the step is small enough.  This
  uses the code under test, so it checks the integration only; the laws themselves are
  checked against the paper in ``test_laws.py`` and ``test_loops.py``.
"""

import numpy as np
import pytest

from deltactl import simulate
from deltactl.control.controllers import CTC, SMC
from tests.reference.derive_ode import cvodes_run


@pytest.mark.parametrize("controller", ["ctc", "smc", "nnsmc"])
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_compiled_engine_equals_python_engine(robot, controller, mode, measured):
    kw = dict(robot=robot, duration=0.05, mode=mode, output_rate=10000.0)
    a = simulate(controller, engine="compiled", **kw)
    b = simulate(controller, engine="python", **kw)
    err = max(np.max(np.abs(a.theta - b.theta)), np.max(np.abs(a.u - b.u)) / np.max(np.abs(b.u)))
    measured("compiled engine vs python engine over 0.05 s, theta (rad) and u (relative)", err)
    assert err <= 1e-14  # measured 0: the same compiled arithmetic in the same order


#: CVODES steps allowed per 10 ms output interval (it needs ~8-16): a broken model fails in seconds.
CVODES_MAX_STEPS = 500

CVODES_CASES = {  # controller, assert (rad), measured (rad)
    "ctc": (CTC(), 5e-9, 1.0e-9),
    "smc-arctan": (SMC(switching="arctan"), 3e-9, 2.3e-10),
}


@pytest.mark.parametrize("name", list(CVODES_CASES))
def test_rk4_chaining_against_cvodes_of_the_derive_law(robot, params, name, measured):
    controller, bound, _ = CVODES_CASES[name]
    res = simulate(controller, robot=robot, output_rate=100.0)
    X0 = np.concatenate([res.theta[0], res.dtheta[0]])
    xf = cvodes_run(controller, params, params.scaled(1.3), X0, res.t, max_num_steps=CVODES_MAX_STEPS)
    err = np.max(np.abs(xf[:, :3] - res.theta[1:]))
    measured(f"RK4 (h = 0.1 ms) vs CVODES (rtol 1e-10) of the derive law over 2 s, {name} (chaining only)",
             err, "rad")
    assert err < bound, f"RK4 vs CVODES: {err:.3g} rad"


@pytest.mark.parametrize("controller", ["smc", "nnsmc"])
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_a_run_in_many_chunks_equals_one_chunk(robot, controller, mode, monkeypatch):
    """The state (NN-SMC's W with it) is carried across chunks; a long horizon recomputes its reference."""
    import deltactl.simulation.horizon as plan_module

    kw = dict(robot=robot, duration=0.3, mode=mode, output_rate=2000.0)
    whole = simulate(controller, **kw)
    monkeypatch.setattr(plan_module, "CHUNK_STEPS", 700)  # 3000 steps in 5 chunks (rounded to periods)
    monkeypatch.setattr(plan_module, "CACHE_STAGES", 1001)  # and the reference computed per chunk
    plan = plan_module.Horizon(robot, duration=0.3, mode=mode, output_rate=2000.0)
    assert len(list(plan.chunks())) >= 4 and plan._chunks is None
    parts = simulate(controller, **kw)
    np.testing.assert_array_equal(parts.t, whole.t)
    np.testing.assert_array_equal(parts.theta, whole.theta)
    np.testing.assert_array_equal(parts.u, whole.u)
