"""How both processes import numba for their compiled kernels
(``vehicle_sil/kernels.py``, ``offboard/issgpr.py``): without its BLAS probe.

numba's CPU target, at its first compile or cache load, imports
``numba.np.arraymath``, whose module-level ``_check_blas`` imports
``scipy.linalg.cython_blas`` to learn whether ``np.dot`` can be compiled.
That import is about 0.1 s of each process's start-up (all of
``scipy.linalg``), on the path of every flight. No kernel of ours calls
``np.dot``, ``@`` or ``np.linalg`` (their loops are written out, in the
reference's order, so that they match it bit for bit): the probe is made
to fail, numba records "no BLAS", and ``scipy.linalg`` stays importable
as before for whoever needs it. Where ``scipy.linalg`` is already loaded
the probe is cheap and left alone. (A kernel that did need BLAS would fail
to compile with numba's "scipy 0.16+ is required for linear algebra", and
its package's test of the kernels with it.)
"""
from __future__ import annotations

import sys


def import_numba():
    """``numba``, imported with its BLAS probe skipped (see the module
    docstring); ImportError if numba is not installed."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        import numba
        return numba
    sys.modules["scipy.linalg"] = None          # an import of it raises ImportError meanwhile
    try:
        import numba
        import numba.np.arraymath  # noqa: F401 - its _check_blas runs now, and fails
    finally:
        if sys.modules.get("scipy.linalg", 0) is None:
            del sys.modules["scipy.linalg"]
    return numba
