"""CMA-ES baseline (package ``cma``, ask/tell) over either search space.

The search starts at the space's initial mean with ``sigma0 = 1`` and per-coordinate scales
``CMA_stds`` = the space's initial std, population = ``batch_size`` (the same budget accounting as
PoWER: one rollout per candidate). cma minimises, so it is told ``-R``. Its own termination criteria
are switched off: the exploration loop stops on the budget or on eq. (28).

No global RNG: cma samples through its ``randn`` option, bound here to the Generator that
:meth:`CMAES.ask` is given; cma's ``seed`` is NaN, so it never touches ``numpy.random``.

State as JSON, not pickles: cma's internal state is a deterministic function of its options, the
normal draws and the fitness values, so :meth:`CMAES.state_dict` stores the start point and, per
generation, the bit-generator state before the ask and the fitness told; :meth:`CMAES.load_state_dict`
rebuilds the strategy and replays ask/tell, which reproduces it bit for bit. A task change
(:meth:`CMAES.on_change`) restarts the strategy at the current mean and per-coordinate spread (the
off-diagonal covariance is dropped), since its evolution paths belong to the old task.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from .base import as_float_list, rng_from_state, rng_state


@dataclass(frozen=True)
class CMAESConfig:
    """Settings of the CMA-ES baseline."""

    batch_size: int = 10
    """Population size lambda (candidates per generation = rollouts per update)."""
    diagonal: bool = False
    """Restrict the covariance to its diagonal (sep-CMA)."""

    def __post_init__(self) -> None:
        if self.batch_size < 2:
            raise InputError(f"CMAESConfig.batch_size must be >= 2, got {self.batch_size}")


class _Randn:
    """cma's ``randn(*shape)``, drawing from whichever Generator is plugged in."""

    def __init__(self) -> None:
        self.rng: np.random.Generator | None = None

    def __call__(self, *shape: int) -> np.ndarray:
        if self.rng is None:
            raise RuntimeError("CMA-ES sampled outside ask()")
        return self.rng.standard_normal(shape)


class CMAES:
    """The CMA-ES explorer (registry name ``cmaes``); satisfies :class:`~grammargrasp.explore.base.Explorer`."""

    name = "cmaes"

    def __init__(self, mean: np.ndarray, std: np.ndarray, config: CMAESConfig = CMAESConfig()) -> None:
        self.config = config
        x0 = np.array(mean, dtype=np.float64).reshape(-1)
        s0 = np.broadcast_to(np.asarray(std, dtype=np.float64), x0.shape).copy()
        if not (np.isfinite(x0).all() and (s0 > 0).all()):
            raise InputError("CMA-ES needs a finite mean and a positive spread")
        if x0.size < 2:
            raise InputError("CMA-ES needs at least 2 parameters")
        self._s_initial = s0.copy()
        self._start(x0, s0)

    def _start(self, x0: np.ndarray, s0: np.ndarray) -> None:
        import cma  # here, not at import: cma pulls in scipy.stats and matplotlib (seconds for every CLI call)

        self.x0, self.s0 = x0.copy(), s0.copy()
        self.history: list[dict[str, Any]] = []
        self._randn = _Randn()
        opts = {"seed": float("nan"), "randn": self._randn, "popsize": self.config.batch_size,
                "CMA_stds": as_float_list(s0), "CMA_diagonal": self.config.diagonal,
                "verbose": -9, "verb_disp": 0, "verb_log": 0, "verb_time": False,
                "tolfun": 0, "tolfunhist": 0, "tolx": 0, "tolflatfitness": 10**9, "tolstagnation": 10**9,
                "tolconditioncov": float("inf"), "maxiter": float("inf"), "maxfevals": float("inf")}
        self.es = cma.CMAEvolutionStrategy(as_float_list(x0), 1.0, opts)
        self._pending: np.ndarray | None = None
        self._pending_rng: dict[str, Any] | None = None

    @property
    def batch_size(self) -> int:
        return self.config.batch_size

    @property
    def mean(self) -> np.ndarray:
        return np.array(self.es.mean, dtype=np.float64)

    @property
    def std(self) -> np.ndarray:
        return np.array(self.es.stds, dtype=np.float64)

    def _ask_with(self, rng: np.random.Generator) -> np.ndarray:
        self._randn.rng = rng
        try:
            return np.array(self.es.ask(), dtype=np.float64)  # (lambda, dim)
        finally:
            self._randn.rng = None

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        self._pending_rng = rng_state(rng)
        self._pending = self._ask_with(rng)
        return self._pending.copy()

    def tell(self, params: np.ndarray, rewards: np.ndarray) -> None:
        if self._pending is None or not np.array_equal(np.asarray(params, dtype=np.float64), self._pending):
            raise ValueError("CMA-ES must be told exactly the batch of its last ask()")
        fitness = [-float(r) for r in np.asarray(rewards, dtype=np.float64).reshape(-1)]
        self.es.tell(list(self._pending), fitness)
        self.history.append({"rng": self._pending_rng, "fitness": fitness})
        self._pending, self._pending_rng = None, None

    def on_change(self) -> None:
        """Restart at the current mean and per-coordinate spread; the old task's paths are dropped."""
        self._start(self.mean, self.std)

    def reset_spread(self) -> None:
        """Restart at the current mean with the initial spread of the first start."""
        self._start(self.mean, self._s_initial)

    def recenter(self, mean: np.ndarray) -> None:
        """Restart at ``mean`` with the current per-coordinate spread."""
        m = np.asarray(mean, dtype=np.float64).reshape(-1)
        if m.shape != self.x0.shape:
            raise InputError(f"recenter: mean has {m.size} components, the policy {self.x0.size}")
        self._start(m, self.std)

    def state_dict(self) -> dict[str, Any]:
        return {"name": self.name, "config": asdict(self.config), "x0": as_float_list(self.x0),
                "s0": as_float_list(self.s0), "s_initial": as_float_list(self._s_initial), "history": self.history}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("name") != self.name:
            raise InputError(f"state is for explorer {state.get('name')!r}, not {self.name!r}")
        self.config = CMAESConfig(**state["config"])
        self._start(np.array(state["x0"], dtype=np.float64), np.array(state["s0"], dtype=np.float64))
        self._s_initial = np.array(state["s_initial"], dtype=np.float64)
        for gen in state["history"]:
            x = self._ask_with(rng_from_state(gen["rng"]))
            self.es.tell(list(x), [float(f) for f in gen["fitness"]])
        self.history = [dict(g) for g in state["history"]]
