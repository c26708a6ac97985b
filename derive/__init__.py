"""Symbolic derivation of the Delta robot model (sympy -> CasADi -> C).

Run ``python -m derive`` (or ``make derive``) to rebuild ``generated/``.
The runtime package ``deltactl`` never imports this package.
"""
