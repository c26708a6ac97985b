"""The order of a lockstep step's statements: each value named once, math calls twinned.

CasADi's algorithm (``casadi.Function.instruction_*``) reuses work slots and computes each
value just before its first use, so the argument of a math call is never ready before the
previous call has run, and two calls never overlap.  Here every instruction's value gets its
own name (the slots' reads resolved to the instructions that wrote them), which frees the
order:

- a sin and a cos of one value become one ``v_sincos`` wherever they are (a *pair*);
- a pair, or a lone sin, cos, asin or atan2 call, takes the next independent one of its kind
  within :data:`WINDOW` instructions as its twin (``v_twin_sincos``, ``v_twin_sin``, ...: both
  chains in one body, side by side) when the twin's arguments need at most :data:`CONE` more
  instructions, none of them such a call, computed first.

Every operation and its operands are unchanged, so every value has the same bits: only the
order of independent statements moves.
"""

import bisect

import casadi as ca

__all__ = ["WINDOW", "CONE", "TWIN_CALLS", "inputs_of", "trig_pairs", "schedule"]

_TRIG = (ca.OP_SIN, ca.OP_COS)
#: The lone math calls that take a twin, and their C names (``v_twin_<name>``).
TWIN_CALLS = {ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_ASIN: "asin", ca.OP_ATAN2: "atan2"}
#: Instructions a call looks ahead for its twin.
WINDOW = 400
#: The most instructions a twin's arguments may need computed ahead of their turn.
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


def _units(f, pairs):
    """``{first: kind}``: each pair (kind ``"sincos"``) and each lone call of :data:`TWIN_CALLS`."""
    seconds = set(pairs.values())
    units = {}
    for k in range(f.n_instructions()):
        if k in pairs:
            units[k] = "sincos"
        elif k not in seconds and f.instruction_id(k) in TWIN_CALLS:
            units[k] = TWIN_CALLS[f.instruction_id(k)]
    return units


def _cone(f, inputs, done, j):
    """The instructions not yet emitted that unit ``j``'s arguments need (in order), or None."""
    need, stack = set(), list(inputs[j])
    while stack:
        i = stack.pop()
        if done[i] or i in need:
            continue
        if f.instruction_id(i) in TWIN_CALLS or len(need) >= CONE:
            return None
        need.add(i)
        stack.extend(inputs[i])
    return sorted(need)


def _twin(f, inputs, done, k, firsts):
    """The first unit of ``firsts`` (one kind, ascending) after ``k`` that can be ``k``'s twin,
    with the instructions its arguments need first; ``(None, [])`` if there is none."""
    for j in firsts[bisect.bisect_right(firsts, k):]:
        if j - k > WINDOW:
            break
        cone = None if done[j] else _cone(f, inputs, done, j)
        if cone is not None:
            return j, cone
    return None, []


def schedule(f, inputs, pairs):
    """The statements in emission order.

    Items: ``("op", k)``, instruction ``k``; ``("pair", k)``, ``k`` and ``pairs[k]``;
    ``("twin", k, j)``, pairs ``k`` and ``j``; ``("twin1", k, j)``, lone calls ``k`` and ``j``.
    Each instruction appears exactly once, after every value it reads.
    """
    done, order = [False] * f.n_instructions(), []
    units = _units(f, pairs)
    by_kind = {}
    for k, kind in units.items():
        by_kind.setdefault(kind, []).append(k)
    for k in range(f.n_instructions()):
        if done[k]:
            continue
        if k not in units:
            order.append(("op", k))
            done[k] = True
            continue
        j, cone = _twin(f, inputs, done, k, by_kind[units[k]])
        for i in cone:
            order.append(("op", i))
            done[i] = True
        paired = units[k] == "sincos"
        if j is None:
            order.append(("pair", k) if paired else ("op", k))
        else:
            order.append(("twin", k, j) if paired else ("twin1", k, j))
        for i in (k, j):
            if i is not None:
                done[i] = True
                if paired:
                    done[pairs[i]] = True
    return order
