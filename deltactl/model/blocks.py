"""A compiled function over any number of columns through a bounded set of maps, a bounded cache.

A CasADi map is built for one batch length and costs memory of its own, so keeping one per
length seen lets memory grow with the number of distinct lengths rather than with the
work.  :class:`Blocked` runs ``n`` columns as whole blocks of :data:`MAP_BLOCK` columns and
the rest as decreasing powers of two: at most ``log2(MAP_BLOCK) + 1`` map sizes per
function, whatever the lengths, and memory in proportion to the batch.  :class:`LRUCache`
bounds the derived objects a library keeps.
"""

import collections
import threading

import numpy as np

__all__ = ["MAP_BLOCK", "CACHE_SIZE", "segments", "Blocked", "LRUCache"]

#: Largest map (columns, a power of two): a longer batch runs as blocks of this many.
MAP_BLOCK = 1024
#: Most derived objects (maps, composed loops) a library keeps; the least recently used goes first.
CACHE_SIZE = 256


def segments(n, block=MAP_BLOCK):
    """``[(lo, hi), ...]`` covering ``range(n)``: whole blocks of ``block``, then powers of two."""
    out, lo = [], 0
    for _ in range(n // block):
        out.append((lo, lo + block))
        lo += block
    size = block
    while lo < n:
        size //= 2
        if n - lo >= size:
            out.append((lo, lo + size))
            lo += size
    return out


class Blocked:
    """``n`` columns (each ``unit`` wide) through ``get(m)``, a callable over ``m`` of them.

    Inputs at the indices in ``shared`` are passed whole; the others are sliced by columns.
    Outputs are the blocks' outputs side by side (one array per output).
    """

    def __init__(self, get, n, shared=(), unit=1):
        self.get, self.n, self.shared, self.unit = get, n, set(shared), unit

    def __call__(self, *args):
        parts = segments(self.n)
        if len(parts) <= 1:  # one map: the arguments as given (any shape of the right size)
            return self.get(self.n)(*args)
        args = [np.asarray(a, dtype=float) for a in args]
        u = self.unit
        outs = [
            self.get(hi - lo)(
                *[a if i in self.shared else a[:, lo * u : hi * u] for i, a in enumerate(args)]
            )
            for lo, hi in parts
        ]
        return outs[0] if len(outs) == 1 else [np.hstack(cols) for cols in zip(*outs)]


class LRUCache:
    """At most ``size`` objects built by key; the least recently used goes first (thread-safe)."""

    def __init__(self, size=CACHE_SIZE):
        self.size, self._items, self._lock = size, collections.OrderedDict(), threading.Lock()

    def get(self, key, build):
        """The object for ``key``, built by ``build()`` if absent."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = build()
        with self._lock:
            self._items[key] = value
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return value

    def __len__(self):
        return len(self._items)
