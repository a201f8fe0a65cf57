"""max_along / min_along give numpy's max / min, value for value, NaN included."""
import numpy as np
import pytest

from industrial_motion.timing.short_axis import SHORT_AXIS, max_along, min_along


@pytest.mark.parametrize("shape, axis", [((3572, 6), 1), ((900, 2), 1), ((300, 6, 15), 1), ((300, 8, 7), 2),
                                         ((40, 3), -1), ((5, 1), 1), ((7, SHORT_AXIS + 1), 1), ((6, 4), 0)])
def test_max_and_min_along_an_axis_equal_numpys(shape, axis):
    a = np.random.default_rng(0).normal(size=shape)
    a.flat[::17] = np.nan
    np.testing.assert_array_equal(max_along(a, axis), np.max(a, axis=axis))
    np.testing.assert_array_equal(min_along(a, axis), np.min(a, axis=axis))


def test_an_empty_axis_is_numpys_error():
    with pytest.raises(ValueError):
        max_along(np.zeros((4, 0)), 1)
