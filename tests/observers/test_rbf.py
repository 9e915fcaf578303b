"""RBF networks (5.17)-(5.19) and their adaptation law."""
import math

import numpy as np
import pytest

from ehs_core.params import ConfigError
from ehs_observers.rbf import RBFNet, RBFParams


def test_gaussian_basis_by_hand():
    net = RBFNet(RBFParams(nodes=3, scales=(2.0,), span=1.0, width=0.5))
    h = net.h([1.0])                  # scaled input 0.5; centres -1, 0, 1; 1/(2 b^2) = 2
    assert h == pytest.approx([math.exp(-2 * 2.25), math.exp(-2 * 0.25), math.exp(-2 * 0.25)])


def test_adaptation_learns_a_function_as_a_gradient_law():
    """With sigma = f - f_hat (a supervised error) the law W' = gamma sigma h converges to a fit."""
    f = lambda x: math.sin(2.0 * x)
    net = RBFNet(RBFParams(nodes=21, scales=(1.0,), span=2.0, width=0.25, gamma=20.0, leak=0.0))
    xs = np.linspace(-1.5, 1.5, 61)
    for _ in range(300):
        for x in xs:
            h = net.h([x])
            net.update(h, f(x) - float(net.W @ h), 1.0, 0.01)
    err = max(abs(net([x]) - f(x)) for x in xs)
    assert err < 0.02


def test_leakage_alone_decays_the_weights_exponentially():
    net = RBFNet(RBFParams(nodes=5, scales=(1.0,), w0=1.0, gamma=0.0, leak=1e3))
    net.update(net.h([0.0]), 0.0, 1.0, 1e-3)
    assert net.W == pytest.approx(np.full(5, math.exp(-1.0)))


def test_rate_is_the_printed_law():
    net = RBFNet(RBFParams(nodes=4, scales=(1.0, 1.0), gamma=0.5, leak=2.0))
    W, h = np.arange(4.0), np.ones(4)
    assert net.rate(W, h, sigma=3.0, q=0.5) == pytest.approx(0.5 * 3.0 * 0.5 * h - 2.0 * W)


def test_bad_rbf_parameters():
    with pytest.raises(ConfigError, match="scales"):
        RBFParams(scales=(1.0, 0.0))
    with pytest.raises(ConfigError, match="width"):
        RBFParams(width=0.0)
    with pytest.raises(ValueError, match="components"):
        RBFNet(RBFParams(scales=(1.0, 1.0))).h([1.0])
