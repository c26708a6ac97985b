"""The lockstep step's statement order (derive/lockstep_order.py): every instruction once, after
what it reads; a sin and a cos of one value paired; independent pairs and calls as twins.

Whether the reordered C computes the same bits is the trajectory tests' job
(tests/validation/test_lockstep.py, bitwise against the scalar engine); this checks the order
itself on small functions whose structure is known by construction.
"""

import casadi as ca

from derive import lockstep_order as lo


def _check_order(f):
    """The schedule of ``f``: each instruction exactly once, each after every value it reads."""
    inputs = lo.inputs_of(f)
    pairs = lo.trig_pairs(f, inputs)
    order = lo.schedule(f, inputs, pairs)
    at = {}
    for pos, item in enumerate(order):
        if item[0] in ("op", "twin1"):
            ks = list(item[1:])
        else:
            ks = [k for j in item[1:] for k in (j, pairs[j])]
        for k in ks:
            assert k not in at, f"instruction {k} scheduled twice"
            at[k] = pos
    assert sorted(at) == list(range(f.n_instructions()))
    for k, deps in enumerate(inputs):
        for d in deps:
            assert at[d] < at[k], (d, k)  # a pair's or twin's arguments too: computed before it
    return order, pairs


def test_pairs_of_independent_angles_become_twins():
    x = ca.SX.sym("x", 3)
    a, b, c = x[0] + 1, 2 * x[1], x[2] - x[0]
    # each pair's argument computed just before it (CasADi's order), the next pair independent
    y = ca.vertcat(ca.sin(a) * ca.cos(a), ca.cos(b) + ca.sin(b), ca.sin(c) / ca.cos(c))
    order, pairs = _check_order(ca.Function("f", [x], [y]))
    assert len(pairs) == 3
    kinds = [item[0] for item in order if item[0] != "op"]
    assert kinds == ["twin", "pair"]  # a with b; c left alone (no third pair to take)


def test_a_pair_that_needs_another_pairs_result_is_not_its_twin():
    x = ca.SX.sym("x")
    s, c = ca.sin(x), ca.cos(x)
    u = s * c + 1  # the second pair's argument reads the first pair's values
    order, pairs = _check_order(ca.Function("f", [x], [ca.sin(u) + ca.cos(u)]))
    assert len(pairs) == 2 and [item[0] for item in order if item[0] != "op"] == ["pair", "pair"]


def test_a_twin_needs_at_most_cone_instructions_early():
    x = ca.SX.sym("x", 2)
    far = x[1]
    for _ in range(lo.CONE + 5):  # a long chain before the second pair's argument
        far = far * 1.0001 + 0.5
    y = ca.vertcat(ca.sin(x[0]) * ca.cos(x[0]), ca.sin(far) - ca.cos(far))
    order, _ = _check_order(ca.Function("f", [x], [y]))
    assert [item[0] for item in order if item[0] != "op"] == ["pair", "pair"]


def test_lone_calls_of_one_function_twin_when_independent():
    x = ca.SX.sym("x", 4)
    y1, y2 = ca.atan2(x[0], x[1] + 1), ca.atan2(x[2] * 3, x[3])  # independent: twins
    z = ca.asin(x[0] / 4)
    w = ca.asin(z / 2)  # reads the first asin: never its twin
    f = ca.Function("f", [x], [ca.vertcat(y1 + y2, w)])
    order, pairs = _check_order(f)
    assert not pairs
    twins = [item for item in order if item[0] == "twin1"]
    assert [f.instruction_id(t[1]) for t in twins] == [ca.OP_ATAN2]
    lone = [item[1] for item in order if item[0] == "op"]
    assert sum(1 for k in lone if f.instruction_id(k) == ca.OP_ASIN) == 2
