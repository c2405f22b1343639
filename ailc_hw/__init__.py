"""ailc-hw: anticipative iterative learning control (Polushin & Tayebi, IFAC 2005) on the CRS A465."""

from ._numba_cache import configure_numba_cache

__version__ = "0.1.0"

configure_numba_cache()
