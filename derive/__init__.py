"""Symbolic derivation of the Delta robot model (sympy -> CasADi -> C).

Run ``python -m derive`` (or ``make derive``) to rebuild ``generated/``.
The runtime package ``deltactl`` never imports this package.  Modules, by concept:

- ``lagrangian``: one leg's energy, mass block and Christoffel terms (sympy), eq. (1);
- ``to_casadi``: sympy -> CasADi SX;
- ``kinematics``: frames, loop closure, closed-form fk / ik / joint reference;
- ``separation``: the separation matrix ``R`` (``dq = R dtheta``) and its rate;
- ``redundant``: the redundant model ``M(q)``, ``C(q, dq)``, ``g(q)``, ``V(q)``;
- ``model``: the reduced model in theta, eq. (2);
- ``functions``: the shared symbols of the exported model functions, CSE'd functions;
- ``closed_loop``: the three controllers and their compiled closed loops;
- ``integrators``: the one integrator, a fixed-step RK4;
- ``registry``: every exported function once (name, builder, doc), which carry derivative
  code, and the check helpers;
- ``derivatives``: the derivative code ``casadi.external`` finds by name (``adj1_``, ``fwd1_adj1_``);
- ``bodies``: the bodies' energies written by hand in numpy, the checks' reference;
- ``checks``: the proofs ``make derive`` runs before writing anything;
- ``export``: ``generated/`` (C, header, manifest).
- ``lockstep``: the closed loops on B lanes at once (``generated/deltactl_lockstep.c``), from the
  same SX; ``lockstep_order`` the order and names of its statements (sin/cos pairs and twins);
  ``lockstep_c`` its fixed C; ``lockstep_xmath`` the exact vector math (glibc's bits).
"""

__all__ = []
