"""ailc-hw: anticipative iterative learning control (Polushin & Tayebi, IFAC 2005) on the CRS A465."""

import os

# BLAS works on 3x3 to 6x6 matrices here: its threads gain nothing and only contend. Two runs at
# once (a sweep's pool) spent 3.3 s in scipy's 3x3 expm instead of 0.1 s, their OpenBLAS threads
# spinning against each other; they could do the same beside a paced loop. One thread, unless the
# user chose; it takes effect where this package is imported before numpy (the CLI, its spawned
# workers, which inherit it).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from ._numba_cache import configure_numba_cache  # noqa: E402

__version__ = "0.1.0"

configure_numba_cache()
