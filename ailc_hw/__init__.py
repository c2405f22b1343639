"""ailc-hw: anticipative iterative learning control (Polushin & Tayebi, IFAC 2005) on the CRS A465."""

__version__ = "0.1.0"
