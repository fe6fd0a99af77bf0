"""The robust objective of a fingertip design: one grasp, simulated under a few perturbed conditions.

A candidate (a pad geometry, mirrored on both fingers, and a TCP pose) is run once under each of
:data:`CONDITIONS`, every one a full MuJoCo episode on the true part:

- ``nominal``: the environment given (``--environment``, else the part's stored one);
- ``pad_friction_-30%``: the pad's friction coefficient times 0.7 (a worn or dusty pad);
- ``mass_+50%``: the part's density times 1.5 (mass and inertia +50 %, same shape);
- ``humidity_90%``: the environment given at 90 % relative humidity (the friction model's water film).

Its score (:class:`RobustScore`): ``objective = success_rate + FORCE_WEIGHT * force_score``, where
``success_rate`` is the share of conditions held, ``holding_force_N`` the worst (largest) least
holding force over the conditions, a condition that failed counting as the full grip force, and
``force_score`` maps it onto [0, 1] on the quality's log scale (1 at the simulator's force floor, 0
at the full grip force). ``FORCE_WEIGHT`` is below 1 / (number of conditions): holding one more
condition always outweighs any saving in force.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..environment import Environment
from ..sim import DEFAULT_CONFIG, EpisodeConfig, FingertipGeometry, GraspOutcome, Scene, SimTarget, run_episode

Condition = Callable[[SimTarget, FingertipGeometry, Environment], tuple[SimTarget, FingertipGeometry, Environment]]

CONDITIONS: dict[str, Condition] = {
    "nominal": lambda t, g, e: (t, g, e),
    "pad_friction_-30%": lambda t, g, e: (t, replace(g, friction=g.friction * 0.7), e),
    "mass_+50%": lambda t, g, e: (replace(t, density=t.density * 1.5), g, e),
    "humidity_90%": lambda t, g, e: (t, g, replace(e, relative_humidity=90.0)),
}
"""The perturbed conditions by name: ``CONDITIONS[name](target, pad, environment)`` -> the three as
simulated under that condition (module docstring). One entry adds a condition."""

FORCE_WEIGHT = 0.2
"""Weight of the force score beside the success rate (below 1 / len(CONDITIONS))."""


@dataclass(frozen=True)
class RobustScore:
    """A candidate's robust objective and its parts."""

    objective: float
    """success_rate + FORCE_WEIGHT * force_score, in [0, 1 + FORCE_WEIGHT]; higher is better."""
    success_rate: float
    """Share of the conditions in which the part was lifted and held."""
    holding_force_N: float
    """Worst least holding force over the conditions, N (the grip force where a condition failed)."""
    force_score: float
    """holding_force_N on the quality's log scale: 1 at the force floor, 0 at the grip force."""
    conditions: dict[str, dict]
    """Per condition: success, least_holding_force_N, failure_reason, quality."""

    def to_dict(self) -> dict:
        return {"objective": self.objective, "success_rate": self.success_rate,
                "holding_force_N": self.holding_force_N, "force_score": self.force_score,
                "conditions": self.conditions}


def robust_score(outcomes: dict[str, GraspOutcome], config: EpisodeConfig = DEFAULT_CONFIG) -> RobustScore:
    """The score of one candidate from its outcome under each condition (module docstring)."""
    forces = [o.least_holding_force_N if o.success and o.least_holding_force_N is not None else config.grip_force
              for o in outcomes.values()]
    rate = float(np.mean([o.success for o in outcomes.values()]))
    worst = float(max(forces))
    span = math.log(config.grip_force / config.force_floor)
    force = min(max(math.log(config.grip_force / max(worst, config.force_floor)) / span, 0.0), 1.0)
    per = {k: {"success": bool(o.success), "least_holding_force_N": o.least_holding_force_N,
               "failure_reason": o.failure_reason, "quality": float(o.quality)} for k, o in outcomes.items()}
    return RobustScore(rate + FORCE_WEIGHT * force, rate, worst, force, per)


class RobustObjective:
    """Scores candidates on one part in one environment; keeps the last few pads' compiled scenes."""

    def __init__(self, target: SimTarget, environment: Environment, conditions: tuple[str, ...] = tuple(CONDITIONS),
                 config: EpisodeConfig = DEFAULT_CONFIG, max_pads: int = 2) -> None:
        unknown = [c for c in conditions if c not in CONDITIONS]
        if unknown or not conditions:
            from ..errors import InputError

            raise InputError(f"unknown condition(s) {unknown or '(none)'}: choose from {', '.join(CONDITIONS)}")
        self.target, self.environment, self.conditions, self.config = target, environment, conditions, config
        self.max_pads = max_pads
        self._scenes: OrderedDict[int, tuple[FingertipGeometry, dict[str, Scene]]] = OrderedDict()
        self.episodes = 0

    def scenes(self, pad: FingertipGeometry) -> dict[str, Scene]:
        """The pad's scene under each condition, compiled once while the pad is among the last few."""
        key = id(pad)
        if key in self._scenes and self._scenes[key][0] is pad:
            self._scenes.move_to_end(key)
            return self._scenes[key][1]
        while len(self._scenes) >= self.max_pads:
            self._scenes.popitem(last=False)
        scenes: dict[str, Scene] = {}
        for name in self.conditions:
            t, g, e = CONDITIONS[name](self.target, pad, self.environment)
            # conditions that change only friction or the environment share one compile (a copy of its model)
            twin = next((sc for sc in scenes.values() if sc.target.mesh is t.mesh and sc.target.density == t.density
                         and sc.tip.centres is g.centres and sc.tip.halves is g.halves), None)
            scenes[name] = Scene(t, g, e, self.config, model_from=twin)
        self._scenes[key] = (pad, scenes)
        return scenes

    def score(self, pad: FingertipGeometry, pose: np.ndarray) -> RobustScore:
        """One candidate: the pad at ``pose`` (7,), an episode under every condition."""
        scenes = self.scenes(pad)
        outcomes = {name: run_episode(scene, np.asarray(pose, dtype=np.float64)) for name, scene in scenes.items()}
        self.episodes += len(outcomes)
        return robust_score(outcomes, self.config)
