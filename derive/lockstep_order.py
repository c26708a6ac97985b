"""The order of a lockstep step's statements: each value named once, sin and cos paired.

CasADi's algorithm (``casadi.Function.instruction_*``) reuses work slots and computes each
value just before its first use, so a sin/cos pair's argument is never ready before the
previous pair has run, and two pairs never overlap.  Here every instruction's value gets its
own name (the slots' reads resolved to the instructions that wrote them), which frees the
order: a sin and a cos of one value become one ``v_sincos`` wherever they are, and a pair
takes the next pair within :data:`WINDOW` instructions as its twin (``v_sincos2``, both chains
side by side) when that pair's argument needs at most :data:`CONE` more instructions, none of
them a sin or a cos, computed first.  Every operation and its operands are unchanged, so
every value has the same bits: only the order of independent statements moves.
"""

import bisect

import casadi as ca

__all__ = ["WINDOW", "CONE", "inputs_of", "trig_pairs", "schedule"]

_TRIG = (ca.OP_SIN, ca.OP_COS)
#: Instructions a pair looks ahead for its twin.
WINDOW = 400
#: The most instructions a twin's argument may need computed ahead of their turn.
CONE = 40


def inputs_of(f):
    """``inputs[k]``: the instructions whose values instruction ``k`` of ``f`` reads."""
    last, inputs = {}, []
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        reads = [] if op in (ca.OP_INPUT, ca.OP_CONST) else f.instruction_input(k)
        inputs.append([last[s] for s in reads])
        if op != ca.OP_OUTPUT:
            last[f.instruction_output(k)[0]] = k
    return inputs


def trig_pairs(f, inputs):
    """``{first: second}``: a sin and a cos of one value, ``first`` the earlier of the two."""
    found = {}
    for k in range(f.n_instructions()):
        if f.instruction_id(k) in _TRIG:
            found.setdefault(inputs[k][0], {}).setdefault(f.instruction_id(k), []).append(k)
    pairs = {}
    for ops in found.values():
        for s, c in zip(ops.get(ca.OP_SIN, []), ops.get(ca.OP_COS, [])):
            pairs[min(s, c)] = max(s, c)
    return pairs


def _cone(f, inputs, done, j):
    """The instructions not yet emitted that pair ``j``'s argument needs (in order), or None."""
    need, stack = set(), [inputs[j][0]]
    while stack:
        i = stack.pop()
        if done[i] or i in need:
            continue
        if f.instruction_id(i) in _TRIG or len(need) >= CONE:
            return None
        need.add(i)
        stack.extend(inputs[i])
    return sorted(need)


def schedule(f, inputs, pairs):
    """The statements in emission order: ``("op", k)``, ``("pair", k)`` or ``("twin", k, j)``.

    ``("pair", k)`` computes instructions ``k`` and ``pairs[k]``; ``("twin", k, j)`` those and
    ``j``, ``pairs[j]``.  Each instruction appears exactly once, after every value it reads.
    """
    done, order, firsts = [False] * f.n_instructions(), [], sorted(pairs)
    for k in range(f.n_instructions()):
        if done[k]:
            continue
        if k not in pairs:
            order.append(("op", k))
            done[k] = True
            continue
        twin = None
        for j in firsts[bisect.bisect_right(firsts, k):]:
            if j - k > WINDOW:
                break
            cone = None if done[j] else _cone(f, inputs, done, j)
            if cone is not None:
                twin = j
                for i in cone:
                    order.append(("op", i))
                    done[i] = True
                break
        order.append(("pair", k) if twin is None else ("twin", k, twin))
        for i in (k, pairs[k]) if twin is None else (k, pairs[k], twin, pairs[twin]):
            done[i] = True
    return order
