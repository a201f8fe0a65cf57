"""Max of an array along one short axis, as one elementwise ``np.maximum`` per entry of that axis.

numpy reduces a short axis with a fixed cost per row of the others: the largest of 6 joint ratios at each of
3,572 samples took 187 µs with ``a.max(axis=1)`` and 29 µs this way, the largest of 2 at each of 3,572 samples
168 µs against 4 µs (measured on this project's 2-core VM). The results are the same values (a max is exact; NaN
propagates through ``np.maximum`` as through ``np.max``). Axes longer than ``SHORT_AXIS`` go to numpy.
"""
import numpy as np

#: Longest axis reduced here entry by entry; numpy's reduction is as fast beyond it (15 entries: 22 µs
#: against 37 µs for 300 rows, measured).
SHORT_AXIS = 8


def max_along(a, axis=-1):
    """``np.max(a, axis=axis)``, a new array."""
    a = np.asarray(a)
    axis = axis % a.ndim
    count = a.shape[axis]
    if count == 0 or count > SHORT_AXIS:
        return np.max(a, axis=axis)
    index = [slice(None)] * a.ndim
    index[axis] = 0
    out = a[tuple(index)]
    for k in range(1, count):
        index[axis] = k
        out = np.maximum(out, a[tuple(index)])  # (faster than into ``out=`` on these strided slices)
    return out.copy() if count == 1 else out
