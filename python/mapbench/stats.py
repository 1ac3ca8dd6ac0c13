"""Is one paradigm better than another, or only luckier? Paired tests over seeds.

Two paradigms run in the same world with the same seed and localisation read the same simulated
log, so their runs are paired: the difference of a metric between them on one seed removes what
the seed did to both. :func:`compare_groups` tests every pair of groups (paradigms) with the
Wilcoxon signed-rank test on those differences, corrects the p-values for the number of pairs
with Holm's step-down method, and gives a bootstrap confidence interval of the mean difference;
a group is *best* only when it is significantly better than every other, otherwise the top is
*tied*.

With ``n`` paired differences the exact two-sided Wilcoxon p-value is at least ``2 / 2**n``
(every difference of one sign): 0.0625 for 5 seeds, so a suite of 5 seeds can never show a
difference at alpha = 0.05, and after Holm over ``k`` pairs it needs ``2 / 2**n < alpha / k``.
:func:`min_seeds` says how many that takes; the report says when a comparison is underpowered.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench.errors import InvalidInputError

if TYPE_CHECKING:
    from collections.abc import Hashable, Mapping

__all__ = [
    "ALPHA",
    "Comparison",
    "PairTest",
    "compare_groups",
    "holm",
    "min_p_value",
    "min_seeds",
]

#: Significance level of the comparisons.
ALPHA = 0.05


def holm(p_values: list[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given (NaN stays NaN and is not
    counted among the tests).

    The ``i``-th smallest of ``m`` p-values is multiplied by ``m - i`` (``i`` from 0), the
    running maximum taken so that the adjusted values keep the order of the raw ones, and
    capped at 1; a hypothesis is rejected at level alpha when its adjusted value is below it.

    References
    ----------
    .. [1] S. Holm, "A Simple Sequentially Rejective Multiple Test Procedure", Scandinavian
       Journal of Statistics 6(2) (1979) 65-70.

    Examples
    --------
    >>> [round(p, 3) for p in holm([0.01, 0.04, 0.03])]
    [0.03, 0.06, 0.06]
    """
    valid = [(p, i) for i, p in enumerate(p_values) if not math.isnan(p)]
    valid.sort()
    m = len(valid)
    out = [math.nan] * len(p_values)
    running = 0.0
    for rank, (p, i) in enumerate(valid):
        running = max(running, min(1.0, (m - rank) * p))
        out[i] = running
    return out


def min_p_value(n: int) -> float:
    """The smallest two-sided p-value the exact Wilcoxon signed-rank test can give for ``n``
    non-zero paired differences: ``2 / 2**n`` (1 for none)."""
    return 1.0 if n <= 0 else min(1.0, 2.0 / 2.0**n)


def min_seeds(pairs: int, alpha: float = ALPHA) -> int:
    """The fewest paired runs with which a difference can be significant at ``alpha`` after
    Holm's correction over ``pairs`` comparisons (the smallest p-value must be below
    ``alpha / pairs``).

    Examples
    --------
    >>> min_seeds(1), min_seeds(15)
    (6, 10)
    """
    n = 1
    while min_p_value(n) >= alpha / max(pairs, 1):
        n += 1
    return n


@dataclass(frozen=True)
class PairTest:
    """The paired comparison of groups ``a`` and ``b`` on one metric.

    Attributes
    ----------
    a, b : str
    n : int
        Paired values (keys both groups have a finite value for).
    mean_a, mean_b : float
        Means over those pairs.
    mean_diff : float
        Mean of ``a - b``.
    ci_low, ci_high : float
        Percentile bootstrap 95 % interval of the mean difference (NaN with fewer than 2
        pairs).
    p : float
        Two-sided Wilcoxon signed-rank p-value (1 when every difference is 0, NaN with no pair).
    p_holm : float
        ``p`` after Holm's correction over every pair of the comparison.
    winner : str or None
        The better group when ``p_holm < alpha``, else None.
    """

    a: str
    b: str
    n: int
    mean_a: float
    mean_b: float
    mean_diff: float
    ci_low: float
    ci_high: float
    p: float
    p_holm: float
    winner: str | None

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Comparison:
    """Every pair of groups compared on one metric (see :func:`compare_groups`).

    Attributes
    ----------
    groups : tuple of str
    tests : tuple of PairTest
    best : str or None
        The group significantly better than every other, if there is one.
    underpowered : bool
        Whether the pairs are too few for any difference to be significant after the
        correction (:func:`min_seeds`).
    alpha : float
    """

    groups: tuple[str, ...]
    tests: tuple[PairTest, ...]
    best: str | None
    underpowered: bool
    alpha: float

    def beats(self, a: str, b: str) -> bool:
        """Whether ``a`` is significantly better than ``b``."""
        return any(t.winner == a and {t.a, t.b} == {a, b} for t in self.tests)


def _wilcoxon(d: np.ndarray) -> float:
    if not len(d):
        return math.nan
    if not d.any():
        return 1.0
    from scipy.stats import wilcoxon

    with warnings.catch_warnings():
        # scipy warns when it falls back from the exact distribution (ties, zeros): the
        # normal approximation it then uses is the documented answer.
        warnings.simplefilter("ignore", UserWarning)
        return float(wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)


def _bootstrap(d: np.ndarray, rng: np.random.Generator, n_boot: int) -> tuple[float, float]:
    if len(d) < 2:
        return math.nan, math.nan
    means = d[rng.integers(0, len(d), size=(n_boot, len(d)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def compare_groups(
    values: Mapping[str, Mapping[Hashable, float | None]],
    *,
    higher_is_better: bool,
    alpha: float = ALPHA,
    n_boot: int = 2000,
    seed: int = 0,
    interval: bool = True,
) -> Comparison:
    """Paired tests between every two groups of values.

    Parameters
    ----------
    values : mapping of group name to mapping of pairing key to value
        E.g. paradigm -> {seed: false-negative rate}; a run of ``a`` pairs with the run of
        ``b`` that has the same key (same world, seed and localisation: the same log). ``None``
        and NaN are left out, pairwise.
    higher_is_better : bool
        The metric's direction.
    alpha : float
        Significance level of the Holm-corrected tests.
    n_boot : int
        Bootstrap resamples of the mean difference.
    seed : int
        Seeds the bootstrap: the same inputs give the same intervals.
    interval : bool
        Compute the bootstrap intervals (without, ``ci_low`` and ``ci_high`` are NaN: for
        callers that need only the tests).

    Returns
    -------
    Comparison

    References
    ----------
    .. [1] F. Wilcoxon, "Individual Comparisons by Ranking Methods", Biometrics Bulletin 1(6)
       (1945) 80-83.
    .. [2] S. Holm (1979), see :func:`holm`.
    .. [3] B. Efron and R. J. Tibshirani, "An Introduction to the Bootstrap", Chapman & Hall
       (1993), the percentile interval.
    """
    if not (0 < alpha < 1):
        raise InvalidInputError(f"alpha must be in (0, 1), got {alpha}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, int) or n_boot < 1:
        raise InvalidInputError(f"n_boot must be a positive integer, got {n_boot!r}")
    groups = tuple(values)
    rng = np.random.default_rng(seed)
    raw = []
    for a, b in combinations(groups, 2):
        va, vb = values[a], values[b]
        keys = [
            k
            for k in va
            if k in vb
            and va[k] is not None
            and vb[k] is not None
            and math.isfinite(float(va[k]))  # type: ignore[arg-type]
            and math.isfinite(float(vb[k]))  # type: ignore[arg-type]
        ]
        xa = np.array([float(va[k]) for k in keys])  # type: ignore[arg-type]
        xb = np.array([float(vb[k]) for k in keys])  # type: ignore[arg-type]
        d = xa - xb
        lo, hi = _bootstrap(d, rng, n_boot) if interval else (math.nan, math.nan)
        raw.append((a, b, xa, xb, d, _wilcoxon(d), lo, hi))
    adjusted = holm([r[5] for r in raw])
    tests = []
    for (a, b, xa, xb, d, p, lo, hi), ph in zip(raw, adjusted, strict=True):
        n = len(d)
        diff = float(d.mean()) if n else math.nan
        winner = None
        if not math.isnan(ph) and ph < alpha and diff != 0:
            a_better = diff > 0 if higher_is_better else diff < 0
            winner = a if a_better else b
        tests.append(
            PairTest(
                a=a,
                b=b,
                n=n,
                mean_a=float(xa.mean()) if n else math.nan,
                mean_b=float(xb.mean()) if n else math.nan,
                mean_diff=diff,
                ci_low=lo,
                ci_high=hi,
                p=p,
                p_holm=ph,
                winner=winner,
            )
        )
    best = None
    for g in groups:
        others = [t for t in tests if g in (t.a, t.b)]
        if others and all(t.winner == g for t in others):
            best = g
    smallest = min((t.n for t in tests), default=0)
    underpowered = bool(tests) and min_p_value(smallest) >= alpha / len(tests)
    return Comparison(groups, tuple(tests), best, underpowered, alpha)
