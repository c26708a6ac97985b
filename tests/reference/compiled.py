"""The robot's compiled model functions over a batch, one CasADi call each, for the numpy loops.

The reference loops call the model terms tens of thousands of times per run, on a few rows
each, where :class:`deltactl.Delta`'s methods spend most of their time checking and
reshaping their inputs.  :func:`evaluate` calls the same compiled function,
``Delta.library[name]`` (the one behind the method of that name), mapped over the rows by
``casadi.Function.map`` and evaluated in a ``casadi.FunctionBuffer``: the same C code on the
same inputs, so the method's values bit for bit, in the method's array layout
(``tests/unit/test_reference_terms.py`` asserts both), at a quarter to a seventh of the
cost per call.  Nothing of the runtime's engines, laws or reference is used.
"""

import numpy as np

__all__ = ["evaluate"]

_CACHE = {}


class _Mapped:
    """``library[name]`` over ``n`` columns in a buffer; outputs as :class:`deltactl.Delta`'s."""

    def __init__(self, robot, name, n):
        f = robot.library[name].map(n)
        self.robot, self.n = robot, n  # the robot is kept: its id stays its own while cached
        self.n_in = f.n_in() - 1  # the last input is the parameter vector p
        # row-major (n, len(p)) is column-major (len(p), n): p in every column
        self.p = np.tile(robot.params.as_vector(), (n, 1))
        self.buf, self.run = f.buffer()
        self.buf.set_arg(self.n_in, memoryview(self.p))
        self.out = []
        for i in range(f.n_out()):
            sp = f.sparsity_out(i)
            nz = None if sp.is_dense() else np.asarray(sp.find())
            self.out.append((sp.nnz(), sp.size1(), sp.size2(), nz))

    def __call__(self, *args):
        # (n, 3) row-major is (3, n) column-major, one column per row of the batch
        keep = [np.ascontiguousarray(a, dtype=float) for a in args]
        for i, a in enumerate(keep):
            self.buf.set_arg(i, memoryview(a))
        outs = [np.empty(nnz) for nnz, _, _, _ in self.out]  # new: no result is overwritten later
        for i, o in enumerate(outs):
            self.buf.set_res(i, memoryview(o))
        self.run()
        if self.buf.ret() != 0:
            raise RuntimeError("evaluating a mapped model function failed")
        res = []
        for o, (_, rows, cols, nz) in zip(outs, self.out):
            if nz is not None:
                full = np.zeros(rows * cols)
                full[nz] = o
                o = full
            o = o.reshape((rows, cols), order="F")
            # Delta's own layout of its results (the same strides, so numpy's arithmetic on them
            # rounds as on the method's): vectors (n, rows), blocks (n, rows, cols / n)
            res.append(o.T if cols == self.n else o.reshape(rows, self.n, -1).transpose(1, 0, 2))
        return res


def evaluate(robot, name, *args):
    """The outputs of ``robot``'s compiled ``name`` at the rows of ``args`` (each (N, 3)), as
    ``robot.<name>`` of the batch gives them: (N, 3) or (N, 3, 3)."""
    key = (id(robot), name, len(args[0]))
    f = _CACHE.get(key)
    if f is None or f.robot is not robot:
        f = _CACHE[key] = _Mapped(robot, name, len(args[0]))
    return f(*args)
