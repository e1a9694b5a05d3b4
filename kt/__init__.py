"""kt: knowledge transfer for learning robot kinematics (Makondo & Rosman, 2019)."""

from kt import numba_cache as _numba_cache

__version__ = "0.1.0"

_numba_cache.prepare()  # drop the kernels compiled from other sources
