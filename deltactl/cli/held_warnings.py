"""Python warnings raised while a command runs, held until it ends: shown after a success, dropped
when it fails, so that a refused command prints its one line and nothing before it."""

import contextlib
import warnings

__all__ = ["held_warnings"]


@contextlib.contextmanager
def held_warnings(stream):
    """Hold the warnings of the ``with`` block; write them on ``stream`` if it ends without an
    exception."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        yield
    for w in caught:  # reached only on success: an exception leaves the block before this line
        stream.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno))
