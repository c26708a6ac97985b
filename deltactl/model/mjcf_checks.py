"""What MuJoCo requires of an exported model, checked before deltactl says the export succeeded.

:func:`check_bodies` refuses up front the masses and inertias MuJoCo's compiler refuses (it
needs no ``mujoco``); :func:`check_loads` loads the XML with MuJoCo when it is installed.
"""

from deltactl.errors import InvalidInput

__all__ = ["MJ_MINVAL", "check_bodies", "check_loads"]

#: MuJoCo's ``mjMINVAL``: it refuses a moving body whose mass or inertia is below it.
MJ_MINVAL = 1e-15


def check_bodies(p, i1c, eps):
    """Refuse the masses and inertias MuJoCo refuses: each moving body's mass and principal
    inertias at least :data:`MJ_MINVAL`, the inertias meeting the triangle inequality."""
    bodies = (
        ("m1", p.m1, (eps, i1c, i1c), "the upper arm"),
        ("m2", p.m2, (eps, p.I2, p.I2), "the rod"),
        ("mP", p.mP + p.payload, (eps, eps, eps), "the platform"),
    )
    for name, mass, inertia, what in bodies:
        if mass < MJ_MINVAL:
            raise InvalidInput(
                f"parameter {name}={mass:g} kg is below MuJoCo's smallest mass "
                f"{MJ_MINVAL:g} kg for {what}; give a larger one"
            )
        a, b, c = sorted(inertia)
        if a < MJ_MINVAL or a + b < c * (1 - 1e-12):
            shown = ", ".join(f"{v:.3g}" for v in inertia)
            raise InvalidInput(
                f"{what}'s principal inertias ({shown}) kg m^2 are below MuJoCo's "
                f"{MJ_MINVAL:g} or break A + B >= C; check {name}, I1, I2 and axial_inertia"
            )


def check_loads(xml):
    """Load ``xml`` with MuJoCo when it is installed: an export is only reported if it loads."""
    try:
        import mujoco
    except ImportError:  # the checks of check_bodies stand in for it
        return
    try:
        mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise InvalidInput(
            f"MuJoCo refuses the model: {' '.join(str(exc).split())[:200]}"
        ) from None
