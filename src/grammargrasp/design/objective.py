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

Only the worst force enters the objective, so :meth:`RobustObjective.score` runs every condition to its
success judgement and then decays the held ones side by side (``sim.episode.decay_to_largest``): a decay
stops once its force can no longer be the worst, and none runs once a condition has failed. The objective
is the one the full episodes give; such a condition's entry has ``least_holding_force_N`` null and
``least_holding_force_at_most_N`` its bound (``full=True`` runs every episode in full; the search scores
its best candidate so before it reports it).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..environment import Environment
from ..sim import DEFAULT_CONFIG, EpisodeConfig, FingertipGeometry, GraspOutcome, Scene, SimTarget, run_episode
from ..sim.episode import Episode, decay_to_largest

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
    """Per condition: success, least_holding_force_N, failure_reason, quality; for a condition whose decay
    stopped once it could not be the worst, least_holding_force_N and quality are None and
    least_holding_force_at_most_N gives its bound (module docstring)."""

    def to_dict(self) -> dict:
        return {"objective": self.objective, "success_rate": self.success_rate,
                "holding_force_N": self.holding_force_N, "force_score": self.force_score,
                "conditions": self.conditions}


def robust_score(outcomes: dict[str, GraspOutcome], config: EpisodeConfig = DEFAULT_CONFIG,
                 bounds: dict[str, float] | None = None) -> RobustScore:
    """The score of one candidate from its outcome under each condition (module docstring). ``bounds``: the
    conditions held whose decay stopped early, each with the largest least holding force it could still
    have given (at most the worst of the others, so the worst is theirs)."""
    bounds = bounds or {}
    forces = [bounds[k] if k in bounds else
              o.least_holding_force_N if o.success and o.least_holding_force_N is not None else config.grip_force
              for k, o in outcomes.items()]
    rate = float(np.mean([o.success for o in outcomes.values()]))
    worst = float(max(forces))
    span = math.log(config.grip_force / config.force_floor)
    force = min(max(math.log(config.grip_force / max(worst, config.force_floor)) / span, 0.0), 1.0)
    per = {}
    for k, o in outcomes.items():
        if k in bounds:
            per[k] = {"success": True, "least_holding_force_N": None, "least_holding_force_at_most_N": bounds[k],
                      "failure_reason": "", "quality": None}
        else:
            per[k] = {"success": bool(o.success), "least_holding_force_N": o.least_holding_force_N,
                      "failure_reason": o.failure_reason, "quality": float(o.quality)}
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

    def score(self, pad: FingertipGeometry, pose: np.ndarray, full: bool = False) -> RobustScore:
        """One candidate: the pad at ``pose`` (7,), an episode under every condition, its decay stopped once
        it cannot matter (module docstring) unless ``full``."""
        scenes = self.scenes(pad)
        pose = np.asarray(pose, dtype=np.float64)
        self.episodes += len(scenes)
        if full:
            return robust_score({name: run_episode(scene, pose) for name, scene in scenes.items()}, self.config)
        episodes = {name: Episode(scene, pose) for name, scene in scenes.items()}
        held = [name for name, e in episodes.items() if e.hold()]  # every condition: the success rate needs each
        bounds: dict[str, float] = {}
        if len(held) == len(episodes):
            _, stopped = decay_to_largest([episodes[name] for name in held])
            bounds = {held[i]: b for i, b in stopped.items()}
        else:  # a failure already makes the worst force the grip force: no decay can matter
            bounds = {name: episodes[name].holding_force_bound() for name in held}
        return robust_score({name: e.outcome() for name, e in episodes.items()}, self.config, bounds)
