"""PoWER (Kober and Peters) over a Gaussian policy on the search space's parameters theta.

The policy is ``theta ~ N(mean, diag(std^2))``. Two updates, picked by ``PoWERConfig.rule``:

``paper`` -- eq. (24) of the paper, over the current batch of N rollouts::

    mean' = mean + eta * sum_i w_i (theta_i - mean),          w_i = R+_i / sum_j R+_j

``episodic`` -- the episodic PoWER of Kober and Peters: importance sampling over the best K rollouts
seen so far (the current batch included, ties broken by age)::

    mean' = mean + sum_k w_k (theta_k - mean),                w_k = R+_k / sum_l R+_l

Returns must be positive: ``R+ = max(R, epsilon)`` (``positive="clip"``) or ``R+ = R - min R + epsilon``
over the rollouts being weighted (``positive="shift"``). With ``adapt_std`` the spread follows the
reward-weighted exploration, ``var_w = sum w (theta - mean)^2`` per dimension (the old mean, as in
Kober and Peters), taken whole by the episodic rule and blended by eta in the paper rule
(``std'^2 = (1 - eta) std^2 + eta var_w``); it is kept within [std_floor, std_ceiling] x the initial std.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from .base import as_float_list

RULES = ("paper", "episodic")
POSITIVE = ("clip", "shift")


@dataclass(frozen=True)
class PoWERConfig:
    """Settings of the PoWER explorer; see the module docstring for the equations."""

    rule: str = "episodic"
    """Mean update: paper (eq. 24 over the current batch) or episodic (best K so far)."""
    batch_size: int = 10
    """N, rollouts per update."""
    eta: float = 1.0
    """Learning rate of the paper rule (in (0, 1]); unused by the episodic rule."""
    best_k: int = 10
    """K, rollouts kept for importance sampling by the episodic rule."""
    positive: str = "shift"
    """How returns are made positive: shift (R - min R + epsilon) or clip (max(R, epsilon))."""
    epsilon: float = 1e-6
    """Smallest positive return (all-zero batches then weigh their rollouts equally)."""
    adapt_std: bool = True
    """Adapt the spread from the reward-weighted exploration (else keep the initial spread)."""
    std_floor: float = 0.05
    """Least spread, as a fraction of the initial spread, per dimension."""
    std_ceiling: float = 2.0
    """Largest spread, as a multiple of the initial spread, per dimension."""
    reopen_without_signal: bool = False
    """When every return being weighted is the same (no rollout preferred, e.g. no grasp has held yet under
    a penalty charged on held grasps only), set the spread back to its initial value instead of taking
    the unweighted spread of the draws, so a policy that arrives narrowed (after a task change) widens
    again until something succeeds (docs/grasp-aware.md, "Re-opening the spread")."""

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise InputError(f"PoWERConfig.rule {self.rule!r}: choose one of {', '.join(RULES)}")
        if self.positive not in POSITIVE:
            raise InputError(f"PoWERConfig.positive {self.positive!r}: choose one of {', '.join(POSITIVE)}")
        if self.batch_size < 1 or self.best_k < 1:
            raise InputError("PoWERConfig.batch_size and best_k must be >= 1")
        if not 0 < self.eta <= 1:
            raise InputError(f"PoWERConfig.eta must lie in (0, 1], got {self.eta}")
        if not self.epsilon > 0:
            raise InputError(f"PoWERConfig.epsilon must be positive, got {self.epsilon}")
        if not 0 < self.std_floor <= 1 <= self.std_ceiling:
            raise InputError("PoWERConfig needs 0 < std_floor <= 1 <= std_ceiling")


def positive_weights(rewards: np.ndarray, positive: str, epsilon: float) -> np.ndarray:
    """(n,) normalised importance weights from returns made positive (see the module docstring)."""
    r = np.asarray(rewards, dtype=np.float64)
    w = np.maximum(r, epsilon) if positive == "clip" else r - r.min() + epsilon
    return w / w.sum()


def weighted_step(mean: np.ndarray, params: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sum_i w_i (theta_i - mean), sum_i w_i (theta_i - mean)^2): the mean step and var_w, per dimension."""
    d = np.asarray(params, dtype=np.float64) - mean[None, :]  # (n, dim)
    return weights @ d, weights @ (d * d)


class PoWER:
    """The PoWER explorer (registry name ``power``); satisfies :class:`~grammargrasp.explore.base.Explorer`."""

    name = "power"

    def __init__(self, mean: np.ndarray, std: np.ndarray, config: PoWERConfig = PoWERConfig()) -> None:
        self.config = config
        self._mean = np.array(mean, dtype=np.float64).reshape(-1)
        self._std = np.broadcast_to(np.asarray(std, dtype=np.float64), self._mean.shape).copy()
        if not (np.isfinite(self._mean).all() and (self._std > 0).all()):
            raise InputError("PoWER needs a finite mean and a positive spread")
        self._std0 = self._std.copy()
        self.memory_params: list[list[float]] = []
        self.memory_rewards: list[float] = []
        self.memory_age: list[int] = []
        self.n_told = 0

    @property
    def batch_size(self) -> int:
        return self.config.batch_size

    @property
    def mean(self) -> np.ndarray:
        return self._mean.copy()

    @property
    def std(self) -> np.ndarray:
        return self._std.copy()

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        eps = rng.standard_normal((self.config.batch_size, self._mean.size))  # (N, dim)
        return self._mean[None, :] + self._std[None, :] * eps

    def _remember(self, params: np.ndarray, rewards: np.ndarray) -> None:
        for p, r in zip(params, rewards, strict=True):
            self.memory_params.append(as_float_list(p))
            self.memory_rewards.append(float(r))
            self.memory_age.append(self.n_told)
            self.n_told += 1
        order = sorted(range(len(self.memory_rewards)), key=lambda i: (-self.memory_rewards[i], self.memory_age[i]))
        keep = order[: self.config.best_k]
        self.memory_params = [self.memory_params[i] for i in keep]
        self.memory_rewards = [self.memory_rewards[i] for i in keep]
        self.memory_age = [self.memory_age[i] for i in keep]

    def tell(self, params: np.ndarray, rewards: np.ndarray) -> None:
        c = self.config
        params = np.asarray(params, dtype=np.float64)
        rewards = np.asarray(rewards, dtype=np.float64).reshape(-1)
        if params.shape != (len(rewards), self._mean.size):
            raise ValueError(f"tell: params {params.shape} do not match rewards {rewards.shape}")
        weighed = rewards
        if c.rule == "paper":
            self.n_told += len(rewards)
            w = positive_weights(rewards, c.positive, c.epsilon)
            step, var_w = weighted_step(self._mean, params, w)
            new_mean = self._mean + c.eta * step
            new_var = (1 - c.eta) * self._std**2 + c.eta * var_w
        else:
            self._remember(params, rewards)
            weighed = np.array(self.memory_rewards)
            w = positive_weights(weighed, c.positive, c.epsilon)
            step, var_w = weighted_step(self._mean, np.array(self.memory_params), w)
            new_mean = self._mean + step
            new_var = var_w
        if c.reopen_without_signal and np.ptp(weighed) == 0:
            self._std = self._std0.copy()
        elif c.adapt_std:
            self._std = np.clip(np.sqrt(new_var), c.std_floor * self._std0, c.std_ceiling * self._std0)
        self._mean = new_mean

    def on_change(self) -> None:
        """Forget the best-K memory (its returns belong to the old task); mean and spread carry over."""
        self.memory_params, self.memory_rewards, self.memory_age = [], [], []

    def reset_spread(self) -> None:
        """Re-open exploration: the spread goes back to its initial value."""
        self._std = self._std0.copy()

    def recenter(self, mean: np.ndarray) -> None:
        """The policy mean becomes ``mean``; spread and memory stay."""
        m = np.asarray(mean, dtype=np.float64).reshape(-1)
        if m.shape != self._mean.shape:
            raise InputError(f"recenter: mean has {m.size} components, the policy {self._mean.size}")
        self._mean = m.copy()

    def state_dict(self) -> dict[str, Any]:
        return {"name": self.name, "config": asdict(self.config), "mean": as_float_list(self._mean),
                "std": as_float_list(self._std), "std0": as_float_list(self._std0),
                "memory_params": self.memory_params, "memory_rewards": self.memory_rewards,
                "memory_age": self.memory_age, "n_told": self.n_told}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("name") != self.name:
            raise InputError(f"state is for explorer {state.get('name')!r}, not {self.name!r}")
        self.config = PoWERConfig(**state["config"])
        self._mean = np.array(state["mean"], dtype=np.float64)
        self._std = np.array(state["std"], dtype=np.float64)
        self._std0 = np.array(state["std0"], dtype=np.float64)
        self.memory_params = [list(map(float, p)) for p in state["memory_params"]]
        self.memory_rewards = [float(r) for r in state["memory_rewards"]]
        self.memory_age = [int(a) for a in state["memory_age"]]
        self.n_told = int(state["n_told"])
