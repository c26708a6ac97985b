"""The physical parameter vector ``p``: its order is written once, here."""

__all__ = ["PARAM_NAMES", "PAPER_VALUES"]

#: Order of the parameter vector ``p`` taken by every exported function.
PARAM_NAMES = ("L1", "L2", "R", "r", "m1", "m2", "mP", "I1", "I2", "g", "damping")

#: The paper's values (SI units); used for the derive-time checks only.
PAPER_VALUES = {
    "L1": 0.3, "L2": 0.8, "R": 0.266, "r": 0.04,
    "m1": 0.416, "m2": 0.39, "mP": 0.3, "I1": 0.0125, "I2": 0.0208,
    "g": 9.81, "damping": 0.0,
}
