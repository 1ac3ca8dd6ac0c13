"""Figures of pursuit-evasion episodes and the pursuit gap (DESIGN section 13).

Sources: the tag rate's interval is Wilson's score interval (E. B. Wilson, "Probable
inference, the law of succession, and statistical inference", J. Am. Stat. Assoc. 22 (1927)
209-212; ``scipy.stats.binomtest``); the median time to tag is the Kaplan-Meier estimate over
censored episodes (E. L. Kaplan and P. Meier, "Nonparametric estimation from incomplete
observations", J. Am. Stat. Assoc. 53 (1958) 457-481; ``scipy.stats.ecdf`` on
``scipy.stats.CensoredData``), its interval read off the estimate's pointwise 95 % band
(Greenwood's variance, as scipy computes it; the median's interval in the manner of R.
Brookmeyer and J. Crowley, Biometrics 38 (1982) 29-41); the restricted mean time to tag is
the area under the Kaplan-Meier curve up to the episode length (P. Royston and M. K. B.
Parmar, BMC Med. Res. Methodol. 13 (2013) 152), which, as every censored episode is censored
at that length, is the mean of ``min(time, length)``; the other means carry Student's t
intervals over episodes, and the gaps paired ones (the two maps play the same start cells).
Entropy is the Shannon entropy [bits] of the pursuer's belief (C. E. Shannon 1948).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mapbench.pursuit.game import Episodes

__all__ = ["PursuitMetrics", "kaplan_meier_median", "pursuit_gap", "summarise"]

#: Confidence level of every interval.
LEVEL = 0.95

#: The figures :func:`pursuit_gap` differences (built minus ideal).
GAP_KEYS = (
    "tag_rate",
    "median_time_to_tag_s",
    "restricted_mean_time_to_tag_s",
    "mean_time_to_tag_s",
    "mean_entropy_bits",
    "entropy_half_life_s",
    "bumps_per_episode",
)


@dataclass(frozen=True)
class PursuitMetrics:
    """The figures of a set of episodes; ``*_ci`` are ``(low, high)`` 95 % intervals, NaN
    where undefined.

    Attributes
    ----------
    episodes : int
    tag_rate : float
        Share of episodes ending in a tag.
    median_time_to_tag_s : float
        Kaplan-Meier median; NaN when fewer than half the episodes are tagged.
    restricted_mean_time_to_tag_s : float
        Mean of ``min(time to tag, episode length)``: censored episodes count their length.
    mean_time_to_tag_s : float
        Mean over the tagged episodes only (NaN with none).
    mean_entropy_bits : float
        Mean of the belief entropy over every time step of every episode (0 after a tag).
    entropy_half_life_s : float
        First time the entropy averaged over episodes falls to half its value at the start;
        NaN when it never does.
    bumps_per_episode : float
    seen_share : float
        Share of the played time steps in which the pursuer saw the evader.
    """

    episodes: int
    tag_rate: float
    tag_rate_ci: tuple[float, float]
    median_time_to_tag_s: float
    median_time_to_tag_ci: tuple[float, float]
    restricted_mean_time_to_tag_s: float
    restricted_mean_time_to_tag_ci: tuple[float, float]
    mean_time_to_tag_s: float
    mean_time_to_tag_ci: tuple[float, float]
    mean_entropy_bits: float
    mean_entropy_ci: tuple[float, float]
    entropy_half_life_s: float
    bumps_per_episode: float
    bumps_ci: tuple[float, float]
    seen_share: float

    def to_dict(self) -> dict[str, Any]:
        """Flat plain values: an interval ``x_ci`` becomes ``x_ci_low`` and ``x_ci_high``."""
        out: dict[str, Any] = {}
        for k, v in asdict(self).items():
            if isinstance(v, tuple):
                out[f"{k}_low"], out[f"{k}_high"] = (float(v[0]), float(v[1]))
            else:
                out[k] = v
        return out


def _t_interval(x: NDArray[np.float64]) -> tuple[float, float]:
    """Student's t interval of the mean of ``x``; NaN with fewer than 2 values."""
    from scipy import stats

    n = len(x)
    if n < 2:
        return (math.nan, math.nan)
    m = float(np.mean(x))
    sd = float(np.std(x, ddof=1))
    if sd == 0.0:
        return (m, m)
    h = float(stats.t.ppf(0.5 + LEVEL / 2, n - 1)) * sd / math.sqrt(n)
    return (m - h, m + h)


def _first_at_most(times: NDArray[np.float64], sf: NDArray[np.float64], level: float) -> float:
    below = np.nonzero(sf <= level + 1e-12)[0]
    return float(times[below[0]]) if len(below) else math.nan


def kaplan_meier_median(
    times_s: NDArray[np.float64], tagged: NDArray[np.bool_]
) -> tuple[float, tuple[float, float]]:
    """The Kaplan-Meier median of right-censored times (``tagged`` False: censored at its
    time) and its 95 % interval from the survival function's pointwise band: the first times
    at which the band's upper and lower edges fall to 0.5. NaN where the curve (or an edge)
    stays above 0.5.

    Examples
    --------
    Three tags at 1, 2, 3 s and two episodes censored at 5 s: the survival function is
    0.8, 0.6, 0.4 after the three tags, so the median is 3 s.

    >>> import numpy as np
    >>> m, _ = kaplan_meier_median(np.array([1.0, 2.0, 3.0, 5.0, 5.0]),
    ...                            np.array([True, True, True, False, False]))
    >>> m
    3.0
    """
    from scipy import stats

    times_s = np.asarray(times_s, dtype=np.float64)
    tagged = np.asarray(tagged, dtype=bool)
    if not tagged.any():
        return math.nan, (math.nan, math.nan)
    data = stats.CensoredData(uncensored=times_s[tagged], right=times_s[~tagged])
    res = stats.ecdf(data)
    sf = res.sf
    median = _first_at_most(sf.quantiles, sf.probabilities, 0.5)
    with warnings.catch_warnings():
        # scipy warns where the band is undefined (the survival function at 0); NaN there.
        warnings.simplefilter("ignore", RuntimeWarning)
        band = sf.confidence_interval(LEVEL)
        lo = np.nan_to_num(band.low.probabilities, nan=0.0)
        hi = np.nan_to_num(band.high.probabilities, nan=1.0)
    return median, (_first_at_most(sf.quantiles, lo, 0.5), _first_at_most(sf.quantiles, hi, 0.5))


def summarise(ep: Episodes) -> PursuitMetrics:
    """The figures of ``ep`` (see :class:`PursuitMetrics` and the module's sources)."""
    from scipy import stats

    n = ep.count
    tagged = ep.tagged
    k = int(tagged.sum())
    ci = stats.binomtest(k, n).proportion_ci(LEVEL, method="wilson")
    times = ep.times_s
    median, median_ci = kaplan_meier_median(times, tagged)
    tt = times[tagged]
    ent = ep.entropy_bits.astype(np.float64)
    per_episode = ent.mean(axis=1)
    curve = ent.mean(axis=0)
    half = (
        _first_at_most(np.arange(len(curve)) * ep.settings.dt_s, curve, 0.5 * float(curve[0]))
        if curve[0] > 0
        else math.nan
    )
    played = np.where(tagged, ep.tag_steps + 1, ep.settings.steps + 1)
    bumps = ep.bumps.astype(np.float64)
    return PursuitMetrics(
        episodes=n,
        tag_rate=k / n,
        tag_rate_ci=(float(ci.low), float(ci.high)),
        median_time_to_tag_s=median,
        median_time_to_tag_ci=median_ci,
        restricted_mean_time_to_tag_s=float(times.mean()),
        restricted_mean_time_to_tag_ci=_t_interval(times),
        mean_time_to_tag_s=float(tt.mean()) if k else math.nan,
        mean_time_to_tag_ci=_t_interval(tt),
        mean_entropy_bits=float(per_episode.mean()),
        mean_entropy_ci=_t_interval(per_episode),
        entropy_half_life_s=half,
        bumps_per_episode=float(bumps.mean()),
        bumps_ci=_t_interval(bumps),
        seen_share=float(ep.seen_steps.sum() / played.sum()),
    )


def pursuit_gap(
    built: Episodes, ideal: Episodes, built_m: PursuitMetrics, ideal_m: PursuitMetrics
) -> dict[str, float]:
    """Built minus ideal for each of :data:`GAP_KEYS`, and paired 95 % intervals
    (``*_ci_low``, ``*_ci_high``) for the tag rate, the restricted mean time, the mean
    entropy and the bumps: Student's t over the per-episode differences (the two runs play
    the same start cells episode by episode)."""
    out = {key: float(getattr(built_m, key) - getattr(ideal_m, key)) for key in GAP_KEYS}
    if built.count != ideal.count:
        return out
    pairs = {
        "tag_rate": (built.tagged.astype(float), ideal.tagged.astype(float)),
        "restricted_mean_time_to_tag_s": (built.times_s, ideal.times_s),
        "mean_entropy_bits": (
            built.entropy_bits.astype(np.float64).mean(axis=1),
            ideal.entropy_bits.astype(np.float64).mean(axis=1),
        ),
        "bumps_per_episode": (built.bumps.astype(float), ideal.bumps.astype(float)),
    }
    for key, (a, b) in pairs.items():
        lo, hi = _t_interval(a - b)
        out[f"{key}_ci_low"], out[f"{key}_ci_high"] = lo, hi
    return out
