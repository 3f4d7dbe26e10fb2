"""Quantiles of the chi-square distribution, cheaply (the gate, the NIS band)."""
from __future__ import annotations

import math


def chi2_ppf(p: float, dof: float) -> float:
    """Chi-square quantile.  One degree of freedom: the square of the normal quantile (exact,
    stdlib); 10 000 or more (the NIS band of a long log): Wilson-Hilferty, relative error
    below 1e-7 for 0.01 <= p <= 0.99 (2e-6 in the far tails); otherwise scipy.special
    (importing it costs 0.1-0.3 s, scipy.stats ~1 s)."""
    from statistics import NormalDist

    if dof == 1:
        return NormalDist().inv_cdf(0.5 + 0.5 * p) ** 2
    if dof >= 10000:
        c = 2.0 / (9.0 * dof)
        return dof * (1.0 - c + NormalDist().inv_cdf(p) * math.sqrt(c)) ** 3
    from scipy.special import gammaincinv
    return float(2.0 * gammaincinv(0.5 * dof, p))


def gate_threshold(p: float) -> float:
    """Chi-square (1 dof) NIS threshold for gate probability p; 0 or >= 1: no gate."""
    if not (0.0 < p < 1.0):
        return math.inf
    return chi2_ppf(p, 1)


#: the normal distribution's 97.5 % point (the 95 % interval's half-width in sd).  Three
#: roundings of it are in use; each is kept as it is (outputs are compared byte for byte
#: across refactorings), named here once:
Z95 = 1.959963984540054      # exact: fit's ACF and error-series MLE intervals (core/)
Z95_2DP = 1.96               # the identification's intervals (estimate/intervals.py)
Z95_6DP = 1.959964           # the profile likelihood's signed root at an interval's end
#: half the 95 % point of chi2(1) (1.96^2 / 2 to two decimals): the likelihood drop at a
#: 95 % interval's end
CHI2_95_HALF = 1.92
#: the 95 % points of chi2(1) and chi2(3) to three decimals: the likelihood-ratio tests' (a
#: physics coefficient's adoption; the correlated baro error's three parameters on the safe
#: side)
CHI2_1_95 = 3.841
CHI2_3_95 = 7.815
