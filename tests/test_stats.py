"""Paired significance tests (mapbench.stats, mapbench.results.compare)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import wilcoxon

from mapbench.errors import InvalidInputError
from mapbench.stats import compare_groups, holm, min_p_value, min_seeds


def _groups(means: dict[str, float], n: int, sd: float, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {g: {k: m + float(rng.normal(0, sd)) for k in range(n)} for g, m in means.items()}


def test_a_known_large_difference_is_better() -> None:
    values = _groups({"a": 0.0, "b": 1.0}, 10, 0.1)
    comp = compare_groups(values, higher_is_better=False)
    (t,) = comp.tests
    # Every difference a - b is about -1: one sign on all 10, exact p = 2 / 2**10.
    assert t.p == pytest.approx(2 / 2**10)
    assert t.winner == "a" and comp.best == "a" and not comp.underpowered
    assert t.ci_low < t.mean_diff < t.ci_high < 0
    assert t.mean_diff == pytest.approx(t.mean_a - t.mean_b)


def test_identical_distributions_are_tied() -> None:
    values = _groups({"a": 0.5, "b": 0.5, "c": 0.5}, 10, 0.1)
    comp = compare_groups(values, higher_is_better=True)
    assert comp.best is None
    assert all(t.winner is None for t in comp.tests)
    # The same log for both: every difference 0, p = 1.
    same = {"a": {0: 0.3, 1: 0.4}, "b": {0: 0.3, 1: 0.4}}
    assert compare_groups(same, higher_is_better=True).tests[0].p == 1.0


def test_holm_is_applied_over_the_pairs() -> None:
    values = _groups({"a": 0.0, "b": 0.3, "c": 0.31, "d": 2.0}, 8, 0.1, seed=3)
    comp = compare_groups(values, higher_is_better=True)
    assert len(comp.tests) == 6
    assert [t.p_holm for t in comp.tests] == holm([t.p for t in comp.tests])
    for t in comp.tests:
        assert t.p_holm >= t.p
        # The raw p-value is scipy's Wilcoxon on the paired differences.
        d = np.array([values[t.a][k] - values[t.b][k] for k in range(8)])
        assert t.p == pytest.approx(wilcoxon(d).pvalue)


def test_holm_by_hand() -> None:
    # p = 0.01, 0.04, 0.03 sorted: 0.01 x 3 = 0.03; 0.03 x 2 = 0.06; 0.04 x 1 = 0.04 -> the
    # running maximum makes it 0.06. NaN stays out of the count.
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.02, math.nan]) == pytest.approx([0.02, math.nan], nan_ok=True)


def test_five_seeds_can_never_be_significant() -> None:
    assert min_p_value(5) == 0.0625
    assert min_seeds(1) == 6  # 2 / 2**6 = 0.031 < 0.05
    assert min_seeds(15) == 10  # 6 paradigms: 15 pairs, 0.05 / 15 = 0.0033 > 2 / 2**10
    values = _groups({"a": 0.0, "b": 5.0}, 5, 0.1)
    comp = compare_groups(values, higher_is_better=True)
    assert comp.underpowered and comp.best is None


def test_missing_values_are_left_out_pairwise() -> None:
    values = {"a": {0: 1.0, 1: None, 2: 3.0}, "b": {0: 0.5, 1: 0.5, 3: 0.5}}
    (t,) = compare_groups(values, higher_is_better=True).tests
    assert t.n == 1 and t.mean_diff == 0.5


def test_bad_arguments() -> None:
    with pytest.raises(InvalidInputError, match="alpha"):
        compare_groups({}, higher_is_better=True, alpha=1.5)
    with pytest.raises(InvalidInputError, match="n_boot"):
        compare_groups({}, higher_is_better=True, n_boot=0)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=2, max_size=12), st.integers(0, 2**31))
def test_seeds_reproduce_and_swapping_groups_flips_the_sign(diffs: list[float], seed: int):
    a = {k: d for k, d in enumerate(diffs)}
    b = {k: 0.0 for k in range(len(diffs))}
    one = compare_groups({"a": a, "b": b}, higher_is_better=True, seed=seed).tests[0]
    again = compare_groups({"a": a, "b": b}, higher_is_better=True, seed=seed).tests[0]
    assert one == again
    flipped = compare_groups({"b": b, "a": a}, higher_is_better=True, seed=seed).tests[0]
    assert flipped.mean_diff == pytest.approx(-one.mean_diff)
    assert flipped.p == pytest.approx(one.p, nan_ok=True)


def test_results_compare_on_a_frame() -> None:
    import pandas as pd

    from mapbench.results import compare

    rng = np.random.default_rng(0)
    rows = []
    for world in ("w1", "w2"):
        for seed in range(10):
            for paradigm, fn in (("good", 0.1), ("bad", 0.6)):
                rows.append(
                    {
                        "world": world,
                        "localisation": "true",
                        "paradigm": paradigm,
                        "seed": seed,
                        "status": "ok",
                        "false_negative_rate": fn + float(rng.normal(0, 0.02)),
                    }
                )
    rows.append({**rows[0], "status": "failed", "false_negative_rate": float("nan")})
    out = compare(pd.DataFrame(rows), "false_negative_rate")
    assert list(out["world"]) == ["w1", "w2"]
    assert (out["winner"] == "good").all() and (out["best"] == "good").all()
    assert (out["n"] == 10).all()
