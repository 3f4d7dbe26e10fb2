"""Small pieces of the fuse pipeline checked against a second implementation."""
import numpy as np
import pytest
from scipy.special import gammaincinv

from baroins_cli.core.stats import chi2_ppf, gate_threshold


@pytest.mark.parametrize("dof", [1, 2, 7, 500, 9999, 10000, 180000])
@pytest.mark.parametrize("p", [1e-4, 0.025, 0.5, 0.9, 0.975, 0.999])
def test_chi2_ppf_matches_scipy(dof, p):
    exact = 2.0 * gammaincinv(0.5 * dof, p)
    # 1 dof: the squared normal quantile (exact); >= 10 000: Wilson-Hilferty
    tol = 1e-12 if dof < 10000 else (1e-7 if 0.01 <= p <= 0.99 else 2e-6)
    assert chi2_ppf(p, dof) == pytest.approx(exact, rel=tol)


def test_gate_threshold_bounds():
    assert gate_threshold(0.0) == np.inf and gate_threshold(1.0) == np.inf
    assert gate_threshold(0.9973) == pytest.approx(9.0, rel=1e-3)   # the 3-sigma gate
