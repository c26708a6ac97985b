"""Which translation unit of ``generated/`` each exported function goes into.

The generated C is split by what needs it, so a first use compiles only what it calls
and the parts compile in parallel (and are cached separately, by hash):

- ``deltactl_model_robot.c``: the model (kinematics, dynamics, regressors);
- ``deltactl_model_loops_{a,b,c}.c``: the control laws and closed-loop steps, a controller's
  ``control_``, ``step_`` and ``block_`` together (a block calls its step);
- ``deltactl_model_derivatives_{1,2}.c``: the derivative code (``adj1_*``, ``fwd1_adj1_*``),
  built only when something asks for derivatives (:func:`deltactl.model_function`).

Every unit is a complete C file (CasADi's helpers are ``static`` in each); the one header
``deltactl_model.h`` declares the functions of all of them.
"""

__all__ = ["RUNTIME_UNITS", "DERIVATIVE_UNITS", "assign_units", "write_if_changed"]

#: The units every run needs, in build order; a closed-loop function goes by its controller.
RUNTIME_UNITS = ("robot", "loops_a", "loops_b", "loops_c")
#: The controllers (and the plant) of each loop unit, about equal in operation count.
_LOOP_UNIT = {
    "ctc": "loops_a",
    "smc": "loops_a",
    "nnsmc": "loops_b",
    "pd": "loops_b",
    "actc": "loops_c",
    "plant": "loops_c",
}
_LOOP_PREFIXES = ("control_", "step_", "block_")
#: Units of the derivative code, filled in order to about equal operation counts.
DERIVATIVE_UNITS = ("derivatives_1", "derivatives_2")


def _loop_unit(name):
    """The unit of a closed-loop function (None for a model function)."""
    if name.startswith("plant_"):
        return _LOOP_UNIT["plant"]
    for prefix in _LOOP_PREFIXES:
        if name.startswith(prefix):
            ctrl = name[len(prefix) :]
            if ctrl not in _LOOP_UNIT:
                raise RuntimeError(
                    f"{name}: controller {ctrl!r} has no unit in derive/units.py _LOOP_UNIT"
                )
            return _LOOP_UNIT[ctrl]
    return None


def assign_units(funcs, derivatives):
    """``{unit: [function names]}``: every exported and every derivative function, in export order.

    Parameters
    ----------
    funcs : dict of str to casadi.Function
        The exported functions.
    derivatives : dict of str to (str, str, casadi.Function)
        The derivative functions (:func:`derive.registry.build_derivatives`).
    """
    units = {u: [] for u in RUNTIME_UNITS + (DERIVATIVE_UNITS if derivatives else ())}
    for name in funcs:
        units[_loop_unit(name) or "robot"].append(name)
    total = sum(d.n_instructions() for _, _, d in derivatives.values())
    done, k = 0, 0
    for dname, (_, _, d) in derivatives.items():
        units[DERIVATIVE_UNITS[k]].append(dname)
        done += d.n_instructions()
        if k + 1 < len(DERIVATIVE_UNITS) and done >= total * (k + 1) / len(DERIVATIVE_UNITS):
            k += 1
    return {u: names for u, names in units.items() if names}


def write_if_changed(path, data):
    """Write ``data`` unless ``path`` holds it already (unchanged: its time, for make)."""
    if not (path.is_file() and path.read_bytes() == data):
        path.write_bytes(data)
