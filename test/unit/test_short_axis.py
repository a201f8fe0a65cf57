"""max_along gives numpy's max, value for value, NaN included, as a new array."""
import numpy as np
import pytest

from industrial_motion.timing.short_axis import SHORT_AXIS, max_along


@pytest.mark.parametrize("shape, axis", [((3572, 6), 1), ((900, 2), 1), ((300, 6, 15), 1), ((300, 8, 7), 2),
                                         ((40, 3), -1), ((5, 1), 1), ((7, SHORT_AXIS + 1), 1), ((6, 4), 0)])
def test_max_along_an_axis_equals_numpys_and_is_a_new_array(shape, axis):
    a = np.random.default_rng(0).normal(size=shape)
    a.flat[::17] = np.nan
    before = a.copy()
    out = max_along(a, axis)
    np.testing.assert_array_equal(out, np.max(a, axis=axis))
    out[...] = 0.0
    np.testing.assert_array_equal(a, before)


def test_an_empty_axis_is_numpys_error():
    with pytest.raises(ValueError):
        max_along(np.zeros((4, 0)), 1)
