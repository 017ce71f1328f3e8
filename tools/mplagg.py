"""matplotlib for files, not screens: :func:`pyplot` selects the Agg backend
and imports ``matplotlib.pyplot`` with no library warning reaching a user's
terminal. A Ctrl-C that lands in that import (matplotlib's 3D projection
module, say) comes out of matplotlib as a ``UserWarning: Unable to import
Axes3D``; the interrupt itself is not lost (``tools.cli.run_main`` ends as
interrupted whatever a library made of it), so the warning is only noise."""
from __future__ import annotations


def pyplot():
    """``matplotlib.pyplot``, on the Agg backend."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    return plt
