"""Lockstep C: the closed-loop RK4 steps advancing B runs at once, from the scalar C's own SX.

For each continuous-mode closed loop ``step_<name>`` (:mod:`derive.closed_loop`) this writes
``lockstep_step_<name>``, the same algorithm (``casadi.Function.instruction_*``, instruction
for instruction, operand for operand) on GCC vectors of ``DELTACTL_LANES`` doubles, in
struct-of-arrays layout ``x[k * B + lane]``, and ``lockstep_run_<name>``, the time loop over
a chunk of RK4 steps that writes the output samples.  For the sampled mode it writes
``lockstep_control_<name>`` and ``lockstep_plant_step`` the same way (from ``control_<name>``
and ``plant_step``) and ``lockstep_sampled_<name>``, the control periods of a chunk: the law
on the measured state, the delay queue, the zero-order hold over the plant's RK4 steps and
the controller state by Euler, as ``deltactl/simulation/engines.py`` composes them for one
run.  ``DELTACTL_MODE`` (1 continuous, 2 sampled, 3 both) selects the parts a build holds.
No operation is changed, fused or
reassociated (build with ``-ffp-contract=off``, never ``-ffast-math``; only independent
statements change places, :mod:`derive.lockstep_order`), so a lane computes what the scalar C
computes bit for bit, except in the vector math functions of glibc's libmvec (sin, cos, ...,
selected per function by ``DELTACTL_VMATH``), which are not correctly rounded.

Branches (``if_else``, ``sign``, ``fmax``, comparisons) are lane-wise selects, never early
exits.  A lane whose state turns non-finite is frozen (its state held at the chunk's start,
its outputs NaN) and its step reported; the other lanes go on.
"""

import hashlib

import casadi as ca

from deltactl.contract import CONTROLLER_NAMES, state_size

from .lockstep_c import PRELUDE, RUN, SAMPLED
from .lockstep_order import TWIN_CALLS, inputs_of, schedule, trig_pairs
from .units import write_if_changed

__all__ = ["LOCKSTEP_NAME", "SHARED_INPUTS", "VECTOR_MATH", "lockstep_source", "write_lockstep"]

LOCKSTEP_NAME = "deltactl_lockstep"
#: Inputs of ``step_*`` every lane shares (one copy, broadcast): the reference and the step.
SHARED_INPUTS = ("ref", "h")
#: The math functions that have a libmvec (AVX2, 4 lanes) version: CasADi op, C name, arity.
VECTOR_MATH = {ca.OP_SIN: ("sin", 1), ca.OP_COS: ("cos", 1), ca.OP_EXP: ("exp", 1), ca.OP_TANH: ("tanh", 1),
               ca.OP_ATAN: ("atan", 1), ca.OP_ASIN: ("asin", 1), ca.OP_ATAN2: ("atan2", 2)}

_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_COMPARE = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!="}


def _const(c):
    """A C double literal of exactly ``c`` (hexadecimal for finite values)."""
    if c != c:
        return "NAN"
    if c in (float("inf"), float("-inf")):
        return "INFINITY" if c > 0 else "(-INFINITY)"
    return float(c).hex()


def _operation(f, k, shared, inputs):
    """The C statement of instruction ``k`` of SX function ``f`` on lane vectors ``v<k>``.

    Each instruction's value is ``v<k>``, declared where it is computed; ``inputs[k]`` are the
    instructions whose values it reads (:func:`derive.lockstep_order.inputs_of`).
    """
    op, out = f.instruction_id(k), f.instruction_output(k)
    a = [f"v{i}" for i in inputs[k]]
    if op == ca.OP_INPUT:
        i, nz = f.instruction_input(k)
        arg = f.name_in(i)
        return f"vd v{k} = bc({arg}[{nz}]);" if arg in shared else f"vd v{k} = ld({arg} + {nz} * B);"
    if op == ca.OP_OUTPUT:
        i, nz = out
        return f"st({f.name_out(i)} + {nz} * B, {a[0]});"
    w = f"vd v{k}"
    if op == ca.OP_CONST:
        return f"{w} = bc({_const(f.instruction_constant(k))});"
    if op in _BINARY:
        return f"{w} = {a[0]} {_BINARY[op]} {a[1]};"
    if op in _COMPARE:
        return f"{w} = truth({a[0]} {_COMPARE[op]} {a[1]});"
    simple = {
        ca.OP_ASSIGN: f"{a[0]}", ca.OP_NEG: f"-{a[0]}", ca.OP_SQ: f"{a[0]} * {a[0]}",
        ca.OP_TWICE: f"bc(2.0) * {a[0]}", ca.OP_INV: f"bc(1.0) / {a[0]}", ca.OP_SQRT: f"v_sqrt({a[0]})",
        ca.OP_FABS: f"v_fabs({a[0]})", ca.OP_SIGN: f"v_sign({a[0]})", ca.OP_NOT: f"truth({a[0]} == 0)",
    }
    if op in simple:
        return f"{w} = {simple[op]};"
    if op in VECTOR_MATH:
        return f"{w} = v_{VECTOR_MATH[op][0]}({', '.join(a)});"
    if op == ca.OP_COPYSIGN:
        return f"{w} = v_copysign({a[0]}, {a[1]});"
    if op in (ca.OP_FMAX, ca.OP_FMIN):
        return f"{w} = v_{'fmax' if op == ca.OP_FMAX else 'fmin'}({a[0]}, {a[1]});"
    if op == ca.OP_AND:
        return f"{w} = truth(({a[0]} != 0) & ({a[1]} != 0));"
    if op == ca.OP_OR:
        return f"{w} = truth(({a[0]} != 0) | ({a[1]} != 0));"
    if op == ca.OP_IF_ELSE_ZERO:  # C's (c ? x : 0): a NaN condition is true
        return f"{w} = (vd)(({a[0]} != 0) & (vl){a[1]});"
    raise NotImplementedError(f"{f.name()}: CasADi operation {op} has no lockstep form")


def _signature(f, prefix):
    """C parameters of ``f``'s lockstep form: shared inputs once, the others per lane."""
    params = []
    for i in range(f.n_in()):
        n = f.name_in(i)
        scalar = f.numel_in(i) == 1 and n in SHARED_INPUTS
        params.append(f"double {n}_s" if scalar else f"const double *restrict {n}")
    params += [f"double *restrict {f.name_out(i)}" for i in range(f.n_out())]
    return f"void {prefix}{f.name()}({', '.join(params)})"


def _call_statement(f, item, inputs, pairs):
    """The statement of a pair (``v_sincos``), two pairs (``v_twin_sincos``) or two lone calls of
    one math function (``v_twin_<name>``), as :func:`derive.lockstep_order.schedule` orders them."""
    if item[0] == "twin1":
        k, j = item[1:]
        args = ", ".join(f"v{i}" for i in [*inputs[k], *inputs[j]])
        return f"vd v{k}, v{j}; v_twin_{TWIN_CALLS[f.instruction_id(k)]}({args}, &v{k}, &v{j});"
    names, args = [], []
    for k in item[1:]:
        s, c = (k, pairs[k]) if f.instruction_id(k) == ca.OP_SIN else (pairs[k], k)
        names += [f"v{s}", f"v{c}"]
        args.append(f"v{inputs[k][0]}")
    call = "v_sincos" if len(args) == 1 else "v_twin_sincos"
    return f"vd {', '.join(names)}; {call}({', '.join(args)}, {', '.join('&' + n for n in names)});"


def step_source(f):
    """``lockstep_<f>``: the C of SX function ``f`` on lane vectors, one statement per instruction."""
    scalars = [f.name_in(i) for i in range(f.n_in()) if f.numel_in(i) == 1 and f.name_in(i) in SHARED_INPUTS]
    lines = [f"/* {f.name()}, {f.n_instructions()} instructions, on B lanes. */", _signature(f, "lockstep_") + " {"]
    lines += [f"  const double {n}[1] = {{{n}_s}};" for n in scalars]
    args = [n if n not in scalars else f"{n}_s" for n in [*f.name_in(), *f.name_out()]]
    lines.append("  " + " ".join(f"(void){n};" for n in args))  # an empty output is never written
    inputs = inputs_of(f)
    pairs = trig_pairs(f, inputs)
    lines += ["  " + (_operation(f, item[1], SHARED_INPUTS, inputs) if item[0] == "op"
                      else _call_statement(f, item, inputs, pairs))
              for item in schedule(f, inputs, pairs)]
    lines.append("}")
    return "\n".join(lines) + "\n"


def lockstep_source(funcs):
    """The lockstep C file's text: every controller's continuous and sampled loops from ``funcs``.

    Parameters
    ----------
    funcs : dict of str to casadi.Function
        The exported functions (:func:`derive.registry.build_exports`); the SX ``step_*`` and
        ``control_*`` of every controller and ``plant_step`` must be there.

    Returns
    -------
    str
    """
    parts = [PRELUDE, "\n#if DELTACTL_MODE & 2  /* the sampled mode's plant, every law's */\n",
             step_source(funcs["plant_step"]), "#endif\n"]
    for i, name in enumerate(CONTROLLER_NAMES):
        nx = state_size(name)
        parts.append(f"\n#if !defined(DELTACTL_ONLY) || DELTACTL_ONLY == {i}  /* {name} */\n")
        parts += ["#if DELTACTL_MODE & 1\n", step_source(funcs[f"step_{name}"]),
                  RUN.format(name=name, nx=nx),
                  "#endif\n#if DELTACTL_MODE & 2\n", step_source(funcs[f"control_{name}"]),
                  SAMPLED.format(name=name, nx=nx, nz=nx - 6), "#endif\n"]
        parts.append(f"#endif  /* {name} */\n")
    return "".join(parts)


def write_lockstep(funcs, out_dir, entries):
    """Write ``<out_dir>/deltactl_lockstep.c``; return the manifest's ``"lockstep"`` section.

    Parameters
    ----------
    funcs : dict of str to casadi.Function
    out_dir : pathlib.Path
    entries : dict
        The manifest's function records (their check values become the lockstep's).

    Returns
    -------
    dict
        The file and its SHA-256, the default lanes, and per controller the scalar function it
        follows, its instruction count, the shared inputs and the check values.
    """
    data = lockstep_source(funcs).encode()
    write_if_changed(out_dir / f"{LOCKSTEP_NAME}.c", data)  # unchanged: make lockstep skips it
    functions = {}
    for name in CONTROLLER_NAMES:
        for of in (f"step_{name}", f"control_{name}"):
            functions[f"lockstep_{of}"] = {
                "of": of, "n_instructions": int(funcs[of].n_instructions()),
                "state_size": state_size(name),
                "shared_inputs": [n for n in SHARED_INPUTS], "check": entries[of]["check"]}
    functions["lockstep_plant_step"] = {
        "of": "plant_step", "n_instructions": int(funcs["plant_step"].n_instructions()),
        "state_size": 6,
        "shared_inputs": [n for n in SHARED_INPUTS], "check": entries["plant_step"]["check"]}
    return {"file": f"{LOCKSTEP_NAME}.c", "sha256": hashlib.sha256(data).hexdigest(), "lanes": 8,
            "vector_math": [v[0] for v in VECTOR_MATH.values()], "functions": functions}


def refresh(out_dir):
    """Rewrite only the lockstep file and its manifest section (and the source hash) in ``out_dir``.

    The rest of ``generated/`` does not depend on this module, so this gives what a full
    ``make derive`` gives, in the time of building the closed-loop steps alone.
    """
    import json
    from pathlib import Path

    from deltactl._sources import source_hash

    from .closed_loop import control_function, plant_step_function, step_function

    out_dir = Path(out_dir)
    manifest = json.loads((out_dir / "manifest.json").read_text())
    funcs = {f"{kind}_{c}": make(c) for c in CONTROLLER_NAMES
             for kind, make in (("step", step_function), ("control", control_function))}
    funcs["plant_step"] = plant_step_function()
    manifest["source_hash"] = source_hash(Path(__file__).resolve().parent)
    manifest["lockstep"] = write_lockstep(funcs, out_dir, manifest["functions"])
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")


if __name__ == "__main__":
    import sys

    refresh(sys.argv[1] if len(sys.argv) > 1 else "generated")
