"""What the twin believes of the human between products (issue 20): the thesis' FIFO memories, and
a model of how a worker changes that carries over from the sub-actions measured to the others.

FIFO (§7): per human (sub-action, sub-agent) the mean of its last L durations, filled at first with
L copies of the table's mean. A sub-action the schedule does not give the human is never measured,
so its belief stays the fresh worker's however tired the worker is.

Shared factor: a worker who tires (or recovers) is slower (or faster) at everything at once, so a
duration is d = f · c_i · μ_i + noise, where μ_i is the fresh mean of sub-action i (the table), f a
factor shared by all the human's sub-actions and c_i a correction of sub-action i, near 1. Every
measurement is kept as its ratio r = d / μ_i in sub-action i's FIFO memory (L long, filled at first
with L ratios of 1: the table). The factor is the mean ratio over all the memories, so a sub-action
not measured lately follows what the others show. The correction is Bayesian: a prior c_i ~ N(1,
CORRECTION_PRIOR_STD²) (a sub-action's change a few per cent off the shared one) and each ratio over
f a measurement of c_i with the sub-action's relative noise σ_i / (μ_i f); its posterior mean departs
from 1 only where the data supports it, and its posterior spread says how little is known of a
sub-action not measured since a change (what `uncertainty` gives, for measuring it on purpose).

The change detector is a two-sided CUSUM on the standardised residuals z = (r − f c_i) / (σ_i / μ_i)
(σ_i the table's standard deviation of sub-action i): the classical test for a shift in a mean
whose size is roughly known and whose time is not, with a known false-alarm rate and a delay of
a few measurements for a shift of a few standard deviations. Its reference value k = δ/2 is tuned
to a shift of δ = CUSUM_SHIFT standard deviations (1 s at the human's 0.5 s: a sixth of a 6 s
sub-action), its threshold h = CUSUM_THRESHOLD. On an alarm every memory forgets what it held
before the estimated change point (the last time the alarming sum was 0): the factor is then the
mean of the measurements since, and follows the step at once, while a steady human, who raises no
alarm, keeps every memory as calm as FIFO's.
"""

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from twin.durations import Duration, DurationTable

ESTIMATORS = ("fifo", "shared-factor")
# How far one sub-action's change may lie from the shared factor, as a fraction (prior std of c_i).
CORRECTION_PRIOR_STD = 0.05
# CUSUM: tuned to a shift of 2 standard deviations (k = 1); h = 5 gives an average run of about 10^5
# steady measurements between false alarms (Siegmund's approximation, one side) and detects a shift
# of 3 standard deviations (×1.3 on a 5 s sub-action at σ = 0.5 s) in about 3 measurements.
CUSUM_SHIFT = 2.0
CUSUM_THRESHOLD = 5.0
Key = tuple[str, str]  # (sub-action, sub-agent)


class FifoMemories:
    """The thesis' baseline (§7): per human (sub-action, sub-agent) the last L durations."""

    def __init__(self, table: DurationTable, humans: frozenset[str], length: int) -> None:
        self.table = table
        self.memories = {key: deque([self._fresh(d)] * length, maxlen=length)
                         for key, d in table.entries.items() if key[1] in humans}
        self.alarms: list[int] = []  # measurement counts at which a change was detected: FIFO detects none

    @staticmethod
    def _fresh(duration: Duration) -> object:
        """What a memory is filled with at first, L times: the table's mean."""
        return duration.mean

    def record(self, sub_action: str, agent: str, seconds: float) -> None:
        self.memories[(sub_action, agent)].append(seconds)

    def mean(self, key: Key) -> float:
        return float(np.mean(self.memories[key]))

    def twin_table(self) -> DurationTable:
        """The table the twin learns on: each human mean replaced by what the memories say."""
        return replace(self.table, entries={
            key: Duration(self.mean(key), d.var) if key in self.memories else d
            for key, d in self.table.entries.items()})


@dataclass
class _Cusum:
    """Two-sided CUSUM sums, and where each was last 0 (the change point an alarm points to)."""

    high: float = 0.0
    low: float = 0.0
    high_since: int = 0
    low_since: int = 0

    def update(self, z: float, index: int, k: float) -> int | None:
        """Add residual `z` (measurement `index`); the estimated change point on an alarm, else None."""
        self.high = max(0.0, self.high + z - k)
        self.low = max(0.0, self.low - z - k)
        if self.high == 0.0:
            self.high_since = index + 1
        if self.low == 0.0:
            self.low_since = index + 1
        if self.high > CUSUM_THRESHOLD or self.low > CUSUM_THRESHOLD:
            return self.high_since if self.high > CUSUM_THRESHOLD else self.low_since
        return None


class SharedFactor(FifoMemories):
    """The shared-factor model with its change detector; the memories hold (measurement index, ratio)."""

    def __init__(self, table: DurationTable, humans: frozenset[str], length: int) -> None:
        super().__init__(table, humans, length)
        self.measured = 0
        self._cusum = _Cusum()

    @staticmethod
    def _fresh(duration: Duration) -> object:
        """The table's mean as a ratio of 1, measured "before the first product" (index -1)."""
        return (-1, 1.0)

    def factor(self) -> float:
        ratios = [ratio for memory in self.memories.values() for _, ratio in memory]
        return float(np.mean(ratios)) if ratios else 1.0

    def _noise(self, key: Key) -> float:
        """Sub-action `key`'s standard deviation σ_i (s, the table's; kept above 0)."""
        return max(np.sqrt(self.table.entries[key].var), 1e-9)

    def correction(self, key: Key, factor: float) -> tuple[float, float]:
        """The posterior mean and standard deviation of sub-action `key`'s correction c_i."""
        noise = self._noise(key) / (self.table.entries[key].mean * factor)
        own = [ratio / factor for _, ratio in self.memories[key]]
        precision = CORRECTION_PRIOR_STD ** -2 + len(own) / noise ** 2
        return (CORRECTION_PRIOR_STD ** -2 + sum(own) / noise ** 2) / precision, precision ** -0.5

    def mean(self, key: Key) -> float:
        factor = self.factor()
        return self.table.entries[key].mean * factor * self.correction(key, factor)[0]

    def uncertainty(self, key: Key) -> float:
        """Standard deviation (s) of what is believed of `key`'s mean duration (its correction's)."""
        factor = self.factor()
        return self.table.entries[key].mean * factor * self.correction(key, factor)[1]

    def record(self, sub_action: str, agent: str, seconds: float) -> None:
        key = (sub_action, agent)
        fresh = self.table.entries[key]
        ratio = seconds / fresh.mean
        expected = self.mean(key) / fresh.mean
        change = self._cusum.update((ratio - expected) / (self._noise(key) / fresh.mean), self.measured,
                                    CUSUM_SHIFT / 2.0)
        self.memories[key].append((self.measured, ratio))
        if change is not None:
            self.alarms.append(self.measured)
            for memory in self.memories.values():
                kept = [entry for entry in memory if entry[0] >= change]
                memory.clear()
                memory.extend(kept)
            self._cusum = _Cusum(high_since=self.measured + 1, low_since=self.measured + 1)
        self.measured += 1


def estimator(name: str, table: DurationTable, humans: frozenset[str], length: int) -> FifoMemories:
    """A fresh estimator of the human by its name (one of ESTIMATORS)."""
    return {"fifo": FifoMemories, "shared-factor": SharedFactor}[name](table, humans, length)
