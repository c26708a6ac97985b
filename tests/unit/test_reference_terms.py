"""The numpy loops' model terms (``tests/reference/compiled.py``) give the robot's methods' bits."""

import numpy as np
import pytest

from deltactl import Delta, Params
from tests.reference.compiled import evaluate

CALLS = {"mass_matrix": 1, "coriolis": 2, "damping": 2, "gravity": 1, "forward_dynamics": 3}
ROBOTS = {"paper": Params.paper(), "paper-x1.3": Params.paper().scaled(1.3),
          "industrial": Params.industrial()}


@pytest.mark.parametrize("params", ROBOTS.values(), ids=ROBOTS.keys())
@pytest.mark.parametrize("n", [1, 3, 7, 8, 1000])
def test_each_term_equals_the_robots_method(params, n):
    robot = Delta(params)
    rng = np.random.default_rng(n)
    args = [rng.uniform(-0.3, 0.6, (n, 3)), rng.normal(0, 2, (n, 3)), rng.normal(0, 10, (n, 3))]
    for name, k in CALLS.items():
        want = getattr(robot, name)(*args[:k])
        got, = evaluate(robot, name, *args[:k])
        assert got.shape == want.shape and got.strides == want.strides, name  # the same layout
        assert np.array_equal(got, want), name
        again, = evaluate(robot, name, *[a[::-1] for a in args[:k]])  # cached buffer, new inputs
        assert np.array_equal(again, want[::-1]) and np.array_equal(got, want), name


def test_two_robots_of_one_size_keep_their_own_parameters():
    a, b = Delta(Params.paper()), Delta(Params.paper().scaled(1.3))
    th = np.tile([[0.1, 0.2, 0.3]], (4, 1))
    assert not np.array_equal(evaluate(a, "gravity", th)[0], evaluate(b, "gravity", th)[0])
    assert np.array_equal(evaluate(a, "gravity", th)[0], a.gravity(th))
    assert np.array_equal(evaluate(b, "gravity", th)[0], b.gravity(th))
