"""Statistics behind the paper's verdicts: inference over seeds and mutual information.

Pure numpy and scipy, apart from torch and the simulators.

**Inference over seeds** (``seed_t_test``). A variant's figure is a mean over training
seeds of a mean over evaluation episodes. A seed is one sample of the training process
(the same seed does not even give the same run: asynchronous updates interleave
differently), so the seeds are the units of a comparison. Two variants are compared
seed by seed (seed s beside seed s, on the same mazes), one difference of episode
means per seed; each difference holds its episodes' noise as well as the seed's. The
held-out mazes are one fixed set, the same for every seed and variant, so the
inference is about that set: the variation of a fresh draw of mazes is not in it (on
the held-out reward comparisons of the kept 8M figures, the standard error of the
mazes' share, the covariance of the seeds' per-maze differences, is 0.000–0.0025,
beside 0.0025–0.020 over the seeds). A fixed baseline set beside every seed contributes its own
episodes' noise to none of the differences' spread, so a comparison with a baseline
reads a little narrower than it is. The interval is Student's t over the per-seed
differences, with n − 1 degrees of freedom:

    mean ± t(0.975, n − 1) · s / √n

It is exact when the per-seed differences are normal and close to it otherwise; a
bootstrap over 3 seeds is not (a resample of one seed three times is 1/27 of the
draws, so the 95% interval is about the range of the three differences, and
it covers a true null 76% of the time: 2,000 simulated nulls, 3 seeds). A studentized
bootstrap needs more seeds than its pivot has distinct resamples (10 for 3 seeds) and
is unstable here. Below 2 seeds there is no spread and no test.

**Many comparisons** (``holm``). A figure decides several comparisons at once; Holm's
step-down adjustment keeps the chance of any false verdict among them at 5% (the
family-wise error rate), for any dependence between them. The paper's claims are few
and each verdict stands on its own, so family-wise control, not the false discovery
rate of Benjamini–Hochberg (which suits screening many exploratory comparisons), is
what "supported" should mean.

**Power** (``minimum_detectable_effect``, ``seeds_needed``). For a two-sided t test of
the per-seed differences at level α, the power at a true effect δ with spread σ over n
seeds is that of the noncentral t with n − 1 degrees of freedom and noncentrality
δ√n / σ. The minimum detectable effect is the δ with 80% power at the n seeds a
comparison has; ``seeds_needed`` is the smallest n with 80% power at a given δ and σ.
At the observed δ and σ this is a post-hoc figure: σ from 3 seeds is uncertain by a
factor of several (``spread_limits``), and the seeds needed scale with σ², so it is
given with the range that σ's 80% interval implies.

**Mutual information** (``mutual_information``). This is the plug-in estimate in bits,
with the Miller–Madow correction, of two discrete sequences. ``permutation_null`` gives
what the same estimator reads on the same data when the pairing is broken, which is the
level a finite sample shows with no dependence at all. The samples of one episode are
not independent (its goal cell is fixed, a symbol may be held for many steps), and a
null that breaks the pairing one sample at a time reads too little where they are not:
``block_permutation_null`` breaks it one episode at a time instead, setting each
episode's X beside another episode's Y.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize
from scipy import stats as sps

ALPHA = 0.05
"""The level of every test: a 95% interval, a verdict at adjusted p < 0.05."""

POWER = 0.8
"""The power of the minimum detectable effect and of ``seeds_needed``."""


@dataclass(frozen=True)
class Interval:
    """A point estimate and its 95% interval."""

    estimate: float
    low: float
    high: float

    @property
    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0

    def __str__(self) -> str:
        return f"{self.estimate:+.3f} [{self.low:+.3f}, {self.high:+.3f}]"


@dataclass(frozen=True)
class SeedTest:
    """A one-sample t test of per-seed values (differences between two variants, seed
    by seed): the values, their mean with its t interval, and the two-sided p-value."""

    values: tuple[float, ...]
    interval: Interval | None
    """None below 2 seeds."""
    p: float
    """Two-sided p-value of "the mean is 0"; nan below 2 seeds."""

    @property
    def seeds(self) -> int:
        return len(self.values)

    @property
    def sd(self) -> float:
        """The standard deviation of the values (n − 1 in the denominator); nan below 2."""
        return float(np.std(self.values, ddof=1)) if self.seeds > 1 else math.nan

    @property
    def estimate(self) -> float:
        return float(np.mean(self.values))


def _finite(values: Sequence[float], name: str) -> np.ndarray:
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if x.size == 0:
        raise ValueError(f"{name}: no values")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: values {x.tolist()} are not all finite numbers")
    return x


def t_half_width(values: Sequence[float], confidence: float = 1 - ALPHA) -> float:
    """Half-width of the t interval of the mean of ``values`` (n − 1 degrees of
    freedom); nan below 2 values or where a value is nan (a seed without the metric)."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if x.size < 2 or not np.all(np.isfinite(x)):
        return math.nan
    q = float(sps.t.ppf(0.5 + confidence / 2, x.size - 1))
    return q * float(x.std(ddof=1)) / math.sqrt(x.size)


def seed_t_test(values: Sequence[float], confidence: float = 1 - ALPHA) -> SeedTest:
    """The t interval and two-sided p-value of the mean of per-seed ``values`` (module
    docstring). Values that do not vary give a zero-width interval and no p-value
    (nan): there is no spread to test against."""
    x = _finite(values, "seed_t_test")
    if x.size < 2:
        return SeedTest(tuple(x.tolist()), None, math.nan)
    mean, half = float(x.mean()), t_half_width(x, confidence)
    sd = float(x.std(ddof=1))
    if sd <= 1e-12 * max(1.0, abs(mean)):  # equal values, up to the mean's rounding
        p = math.nan
    else:
        t = mean / (sd / math.sqrt(x.size))
        p = float(2 * sps.t.sf(abs(t), x.size - 1))
    return SeedTest(tuple(x.tolist()), Interval(mean, mean - half, mean + half), p)


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values, in the order given: the k-th smallest of m
    is multiplied by m − k + 1, kept from falling below the one before it, and capped
    at 1. A nan (a comparison without a test) stays nan and is not counted in m."""
    p = np.asarray(p_values, dtype=np.float64).reshape(-1)
    out = np.full(p.shape, np.nan)
    tested = np.flatnonzero(~np.isnan(p))
    if tested.size == 0:
        return out
    if np.any((p[tested] < 0) | (p[tested] > 1)):
        raise ValueError(f"holm: p-values {p.tolist()} must lie in [0, 1]")
    order = tested[np.argsort(p[tested], kind="stable")]
    m = order.size
    scaled = p[order] * (m - np.arange(m))
    out[order] = np.minimum(np.maximum.accumulate(scaled), 1.0)
    return out


def power(effect: float, sd: float, seeds: int, alpha: float = ALPHA) -> float:
    """Power of the two-sided t test of per-seed values at level ``alpha`` when their
    true mean is ``effect`` and their spread ``sd``, over ``seeds`` seeds."""
    if seeds < 2:
        return math.nan
    df = seeds - 1
    critical = float(sps.t.ppf(1 - alpha / 2, df))
    if sd == 0.0:
        return 1.0 if effect != 0.0 else alpha
    ncp = abs(effect) * math.sqrt(seeds) / sd
    # The far tail (below −critical) is negligible once ncp is large, where scipy's
    # noncentral t can read it as nan.
    far = float(np.nan_to_num(sps.nct.cdf(-critical, df, ncp)))
    return float(sps.nct.sf(critical, df, ncp)) + far


def minimum_detectable_effect(
    sd: float, seeds: int, alpha: float = ALPHA, target: float = POWER
) -> float:
    """The smallest true mean the two-sided t test at ``alpha`` finds with probability
    ``target`` over ``seeds`` seeds of spread ``sd``; nan below 2 seeds or without sd."""
    if seeds < 2 or not math.isfinite(sd):
        return math.nan
    if sd == 0.0:
        return 0.0

    def gap(ncp: float) -> float:
        return power(ncp * sd / math.sqrt(seeds), sd, seeds, alpha) - target

    high = 1.0
    while gap(high) < 0:  # power rises with the noncentrality: bracket its crossing
        high *= 2.0
    ncp = optimize.brentq(gap, 0.0, high, xtol=1e-10)
    return ncp * sd / math.sqrt(seeds)


def spread_limits(sd: float, seeds: int, confidence: float = 0.8) -> tuple[float, float]:
    """The ``confidence`` interval of a normal spread whose estimate from ``seeds``
    values is ``sd`` (chi-square with n − 1 degrees of freedom); nans below 2 seeds."""
    if seeds < 2 or not math.isfinite(sd):
        return math.nan, math.nan
    df = seeds - 1
    tail = (1 - confidence) / 2
    low = sd * math.sqrt(df / float(sps.chi2.ppf(1 - tail, df)))
    high = sd * math.sqrt(df / float(sps.chi2.ppf(tail, df)))
    return low, high


def seeds_needed(
    effect: float, sd: float, alpha: float = ALPHA, target: float = POWER, most: int = 50
) -> int | None:
    """The fewest seeds (≥ 2) whose two-sided t test at ``alpha`` finds a true mean of
    ``effect`` with spread ``sd`` with probability ``target``; None where more than
    ``most`` would be needed (or the effect is 0)."""
    if not (math.isfinite(effect) and math.isfinite(sd)) or effect == 0.0:
        return None
    for n in range(2, most + 1):
        if power(effect, sd, n, alpha) >= target:
            return n
    return None


def _codes(values: np.ndarray) -> tuple[np.ndarray, int]:
    """Integer codes 0..K-1 of any discrete values, and K."""
    uniques, codes = np.unique(values, return_inverse=True)
    return codes.reshape(-1), len(uniques)


def mutual_information(x: Sequence[int] | np.ndarray, y: Sequence[int] | np.ndarray) -> float:
    """I(X; Y) in bits of paired discrete samples, plug-in with the Miller–Madow correction.

    Each entropy gets its own Miller–Madow correction, (m − 1) / (2 n ln 2) with m the
    values seen, so I = H(X) + H(Y) − H(X, Y) has the correction
    (m_X + m_Y − m_XY − 1) / (2 n ln 2). That removes most of the plug-in's upward
    bias when many symbols are rare. Clipped at 0.
    """
    xs, ys = np.asarray(x).reshape(-1), np.asarray(y).reshape(-1)
    if xs.size != ys.size:
        raise ValueError(f"mutual_information: {xs.size} x values vs {ys.size} y values")
    n = xs.size
    if n == 0:
        raise ValueError("mutual_information: no samples")
    cx, kx = _codes(xs)
    cy, ky = _codes(ys)
    joint = np.bincount(cx * ky + cy, minlength=kx * ky).astype(np.float64)
    px = np.bincount(cx, minlength=kx) / n
    py = np.bincount(cy, minlength=ky) / n
    pxy = joint / n
    nz = pxy > 0
    plug_in = float(np.sum(pxy[nz] * np.log2(pxy[nz] / np.outer(px, py).reshape(-1)[nz])))
    correction = (kx + ky - int(nz.sum()) - 1) / (2.0 * n * np.log(2.0))
    return max(0.0, plug_in + correction)


def entropy(x: Sequence[int] | np.ndarray) -> float:
    """H(X) in bits, plug-in with the Miller–Madow correction."""
    codes, k = _codes(np.asarray(x))
    if codes.size == 0:
        raise ValueError("entropy: no samples")
    p = np.bincount(codes, minlength=k) / codes.size
    p = p[p > 0]
    return float(-np.sum(p * np.log2(p)) + (p.size - 1) / (2.0 * codes.size * np.log(2.0)))


def permutation_null(
    x: Sequence[int] | np.ndarray,
    y: Sequence[int] | np.ndarray,
    rng: np.random.Generator,
    draws: int = 20,
) -> tuple[float, float]:
    """Mean and maximum of ``mutual_information`` over ``draws`` random pairings of the
    same samples: what the estimator reads when X and Y are independent."""
    xs, ys = np.asarray(x).reshape(-1), np.asarray(y).reshape(-1)
    values = [mutual_information(xs, ys[rng.permutation(ys.size)]) for _ in range(draws)]
    return float(np.mean(values)), float(np.max(values))


def derangement(rows: int, rng: np.random.Generator) -> np.ndarray:
    """int (rows,) a random cycle through ``rows`` ≥ 2 rows: row ``i`` reads row
    ``order[i]``, and no row reads its own."""
    if rows < 2:
        raise ValueError(f"rows={rows!r} is invalid: a derangement needs at least 2 rows")
    cycle = rng.permutation(rows)
    order = np.empty(rows, np.int64)
    order[cycle] = np.roll(cycle, 1)
    return order


def block_permutation_null(
    x: Sequence[int] | np.ndarray,
    y: Sequence[int] | np.ndarray,
    blocks: Sequence[int] | np.ndarray,
    rng: np.random.Generator,
    draws: int = 20,
) -> tuple[float, float] | None:
    """Mean and maximum of ``mutual_information`` over ``draws`` pairings that break the
    X–Y pairing across blocks (episodes), keeping each series' order within its block.

    Each draw sends every block to another one (``derangement``): block b's X samples,
    in order, sit beside block ``order[b]``'s Y samples in order, repeated cyclically or
    cut to b's length. What the estimator reads then is what samples correlated within
    an episode show with no dependence between X and Y across episodes. None with fewer
    than 2 blocks, where no other block exists.
    """
    xs, ys = np.asarray(x).reshape(-1), np.asarray(y).reshape(-1)
    bs = np.asarray(blocks).reshape(-1)
    if not xs.size == ys.size == bs.size:
        raise ValueError(
            f"block_permutation_null: {xs.size} x values, {ys.size} y values and "
            f"{bs.size} block labels; expected as many of each"
        )
    labels, inverse = np.unique(bs, return_inverse=True)
    if labels.size < 2:
        return None
    order = np.argsort(inverse, kind="stable")  # grouped by block, in sample order
    xs, ys = xs[order], ys[order]
    counts = np.bincount(inverse)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    block = np.repeat(np.arange(labels.size), counts)
    within = np.arange(xs.size) - starts[block]  # each sample's place in its block
    values = []
    for _ in range(draws):
        partner = derangement(labels.size, rng)[block]
        values.append(mutual_information(xs, ys[starts[partner] + within % counts[partner]]))
    return float(np.mean(values)), float(np.max(values))
