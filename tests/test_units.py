"""Unit conversions at the edges: the plant outputs' controlled pair in edge units, bar <-> Pa."""

import numpy as np
import pytest

from airpath.engine.model import NY, OUT
from airpath.engine.simulate import p_im_bar_x_egr
from airpath.units import PA_PER_BAR, bar_to_pa, pa_to_bar

RNG = np.random.default_rng(7)


def plant_outputs(shape):
    """Outputs (*shape, NY) with p_im in Pa and x_egr in [0, 0.5], the rest random."""
    y = RNG.uniform(0.0, 1.0, (*shape, NY))
    y[..., OUT["p_im_pa"]] = RNG.uniform(0.8e5, 3.5e5, shape)
    y[..., OUT["x_egr"]] = RNG.uniform(0.0, 0.5, shape)
    return y


@pytest.mark.parametrize("shape", [(), (40,), (6, 40), (3, 5, 40)])
def test_controlled_pair_is_the_division_by_1e5_bit_for_bit(shape):
    y = plant_outputs(shape)
    p_im, x_egr = p_im_bar_x_egr(y)
    assert np.shape(p_im) == shape and np.shape(x_egr) == shape
    # bitwise, not approximately: the study's tables are compared byte for byte
    np.testing.assert_array_equal(p_im, y[..., OUT["p_im_pa"]] / 1e5, strict=True)
    np.testing.assert_array_equal(x_egr, y[..., OUT["x_egr"]], strict=True)
    # the pair is p_im, not p_em (index 1), and x_egr, not an index-neighbour
    assert not np.array_equal(p_im, y[..., OUT["p_em_pa"]] / 1e5)


def test_one_output_vector_gives_scalars():
    y = plant_outputs(())
    p_im, x_egr = p_im_bar_x_egr(y)
    assert isinstance(p_im, np.floating) and isinstance(x_egr, np.floating)
    assert p_im == y[OUT["p_im_pa"]] / 1e5 and 0.8 <= p_im <= 3.5


def test_bar_and_pa_round_trip():
    assert PA_PER_BAR == 1e5
    p_bar = RNG.uniform(0.5, 4.0, 1000)
    np.testing.assert_array_equal(bar_to_pa(p_bar), p_bar * 1e5)
    np.testing.assert_array_equal(pa_to_bar(p_bar * 1e5), p_bar * 1e5 / 1e5)
    # a multiplication and a division, each correctly rounded: back within one ulp
    np.testing.assert_array_max_ulp(pa_to_bar(bar_to_pa(p_bar)), p_bar, maxulp=1)
    assert pa_to_bar(101325.0) == pytest.approx(1.01325, rel=1e-15)
    assert bar_to_pa([1.0, 2.5]).tolist() == [1e5, 2.5e5]
