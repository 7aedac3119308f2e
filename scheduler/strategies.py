"""The α and ε strategies of thesis §5.2.1.1 (figure 5.1), one value per learning episode.

α: A decreases linearly from 1; B is 0.95 up to 85% of the learning phase, then decreases linearly.
ε: C decreases exponentially from 1; D1/D2/D3 are 0.6/0.5/0.4 up to 40%/50%/60% of the phase, then
decrease exponentially. Every trend reaches 0 at the last learning episode (§5.2.1.1). The thesis
gives the shape only as a figure, so the exponential is ours: e^(−kx) rescaled to run from the start
value to exactly 0 over the decreasing part x ∈ [0, 1], with k = EXPONENTIAL_RATE.
"""

from collections.abc import Callable

import numpy as np

from twin.errors import YumiCellError

EXPONENTIAL_RATE = 5.0

# name: (start value, fraction of the learning phase it is held for)
ALPHA_TRENDS = {"A": (1.0, 0.0), "B": (0.95, 0.85)}
EPSILON_TRENDS = {"C": (1.0, 0.0), "D1": (0.6, 0.4), "D2": (0.5, 0.5), "D3": (0.4, 0.6)}
STRATEGIES = tuple(f"{alpha}-{eps}" for alpha in ALPHA_TRENDS for eps in EPSILON_TRENDS)


def _phase(episodes: int) -> np.ndarray:
    """Position of each episode in the learning phase, 0 at the first and 1 at the last."""
    return np.linspace(0.0, 1.0, episodes) if episodes > 1 else np.ones(1)


def _held_then(start: float, hold: float, episodes: int,
               decrease: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    x = _phase(episodes)
    falling = np.clip((x - hold) / (1.0 - hold), 0.0, 1.0)
    return start * decrease(falling)


def _linear(x: np.ndarray) -> np.ndarray:
    return 1.0 - x


def _exponential(x: np.ndarray) -> np.ndarray:
    floor = np.exp(-EXPONENTIAL_RATE)
    return (np.exp(-EXPONENTIAL_RATE * x) - floor) / (1.0 - floor)


def parse_strategy(name: str) -> tuple[str, str]:
    """'B-C' → ('B', 'C'); a user error for anything not in §5.2.1.1."""
    if name not in STRATEGIES:
        raise YumiCellError(f"unknown strategy {name!r}: choose one of {', '.join(STRATEGIES)}")
    alpha, epsilon = name.split("-")
    return alpha, epsilon


def alpha_schedule(trend: str, episodes: int) -> np.ndarray:
    """Forgetting factor α of each learning episode (strategy A or B)."""
    start, hold = ALPHA_TRENDS[trend]
    return _held_then(start, hold, episodes, _linear)


def epsilon_schedule(trend: str, episodes: int) -> np.ndarray:
    """Exploration probability ε of each learning episode (strategy C, D1, D2 or D3)."""
    start, hold = EPSILON_TRENDS[trend]
    return _held_then(start, hold, episodes, _exponential)
