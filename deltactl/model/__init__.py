"""The robot model: parameters, the compiled library, ``Delta``, linearisation, MJCF."""
