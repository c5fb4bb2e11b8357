"""The one angle wrap: scalars for the twin and rrn, arrays for the sim's fleet."""

import numpy as np
import pytest

from common.angles import wrap_deg


@pytest.mark.parametrize("angle,wrapped", [(190.0, -170.0), (-180.0, -180.0), (180.0, -180.0), (359.0, -1.0)])
def test_wrap_deg(angle: float, wrapped: float):
    assert wrap_deg(angle) == pytest.approx(wrapped)


def test_wrap_deg_wraps_each_element_of_an_array():
    assert wrap_deg(np.array([190.0, -190.0, 720.0, 45.0])).tolist() == pytest.approx(
        [-170.0, 170.0, 0.0, 45.0]
    )
