"""Ambient conditions of a grasp and the ONE model that maps them onto contact friction.

:class:`Environment` holds relative humidity, air temperature, irradiance and gravity. Its effect on
the simulator is a single multiplicative friction factor from :class:`FrictionModel`, applied to every
contact that involves the (PLA) part. This is a MODEL with stated assumptions, not measured fact:

* Humidity: adsorbed water raises the adhesive (capillary) part of polymer friction mildly up to a peak
  humidity, beyond which a water film starts to lubricate. Modelled as the bump
  ``h(RH) = 1 + a_h * x * exp(1 - x)`` with ``x = RH / rh_peak`` (``h(0) = 1``, maximum ``1 + a_h``
  at ``rh_peak``, decaying above).
* Temperature: the polymers soften as they warm, and the model lets friction fall gently with the
  SURFACE temperature: ``g(Ts) = exp(-a_t * (Ts - t_ref))``.
* Irradiance heats the surface above the air: ``Ts = T + k_irr * irradiance`` (absorptivity over a
  convective film coefficient, ~0.6 / 20 W m^-2 K^-1 = 0.03 K per W m^-2).
* The part's and the pad's friction coefficients are quoted at the reference conditions
  (``rh_ref``, ``t_ref``, no irradiance), so the factor is normalised to exactly 1 there:
  ``factor = h(RH) g(Ts) / (h(rh_ref) g(t_ref))``, clipped to ``[factor_min, factor_max]`` as a guard.
* Gravity only sets the simulator's gravity (magnitude along -z; 0 is on-orbit). Nothing else in the
  contact (stiffness, damping, adhesion) is modelled as depending on the environment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

ENVIRONMENT_NAMES = ("relative_humidity_pct", "temperature_C", "irradiance_W_m2")

# Valid ranges, inclusive: (low, high). Chosen to cover lab, outdoor and on-orbit conditions.
_RANGES = {
    "relative_humidity": (0.0, 100.0),
    "temperature": (-40.0, 80.0),
    "irradiance": (0.0, 1500.0),
    "gravity": (0.0, 30.0),
}


@dataclass(frozen=True)
class FrictionModel:
    """Parameters of the environment -> friction factor model (see the module docstring)."""

    a_h: float = 0.15
    """Relative friction gain from humidity at its peak (0.15: +15 % at ``rh_peak`` over dry)."""
    rh_peak: float = 60.0
    """Relative humidity (%) of the friction peak; above it a water film starts to lubricate."""
    a_t: float = 0.004
    """Friction loss per kelvin of surface temperature, 1/K (0.004: -4 % per 10 K)."""
    k_irr: float = 0.03
    """Surface heating per unit irradiance, K per W/m^2 (absorptivity / convective coefficient)."""
    rh_ref: float = 50.0
    """Relative humidity (%) at which the part's and the pad's friction coefficients are quoted."""
    t_ref: float = 20.0
    """Temperature (degC) at which the friction coefficients are quoted."""
    factor_min: float = 0.3
    """Lower guard on the factor."""
    factor_max: float = 2.0
    """Upper guard on the factor."""

    def __post_init__(self) -> None:
        for name in ("a_h", "a_t", "k_irr"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"FrictionModel.{name} must be finite and >= 0, got {v}")
        if not (math.isfinite(self.rh_peak) and self.rh_peak > 0):
            raise InputError(f"FrictionModel.rh_peak must be > 0, got {self.rh_peak}")
        if not (0 < self.factor_min <= 1 <= self.factor_max):
            raise InputError("FrictionModel needs 0 < factor_min <= 1 <= factor_max")

    def humidity_gain(self, rh: float) -> float:
        """``h(RH)``: the humidity bump, 1 when dry."""
        x = rh / self.rh_peak
        return 1.0 + self.a_h * x * math.exp(1.0 - x)

    def surface_temperature(self, temperature: float, irradiance: float) -> float:
        """Surface temperature, degC: air temperature plus radiative heating."""
        return temperature + self.k_irr * irradiance

    def factor(self, rh: float, temperature: float, irradiance: float) -> float:
        """Friction multiplier relative to the reference conditions (exactly 1 there)."""
        ts = self.surface_temperature(temperature, irradiance)
        raw = self.humidity_gain(rh) * math.exp(-self.a_t * (ts - self.t_ref))
        ref = self.humidity_gain(self.rh_ref)
        return float(min(max(raw / ref, self.factor_min), self.factor_max))


DEFAULT_FRICTION_MODEL = FrictionModel()


@dataclass(frozen=True)
class Environment:
    """Ambient conditions of one grasp. Vector form: ``[RH %, T degC, irradiance W/m^2]``."""

    relative_humidity: float = 50.0
    """Relative humidity, percent, 0-100."""
    temperature: float = 20.0
    """Air temperature, degC, -40 to 80."""
    irradiance: float = 0.0
    """Radiant flux on the parts (e.g. sunlight), W/m^2, 0-1500."""
    gravity: float = 9.81
    """Gravitational acceleration along -z, m/s^2, 0 (on-orbit) to 30."""
    model: FrictionModel = field(default=DEFAULT_FRICTION_MODEL, compare=True)
    """The environment -> friction model (its parameters are part of the environment's identity)."""

    def __post_init__(self) -> None:
        for name, (lo, hi) in _RANGES.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
                raise InputError(f"Environment.{name} must be a number, got {v!r}")
            if not math.isfinite(float(v)) or not lo <= float(v) <= hi:
                raise InputError(f"Environment.{name} must be finite and in [{lo:g}, {hi:g}], got {v}")
            object.__setattr__(self, name, float(v))

    @property
    def friction_factor(self) -> float:
        """Multiplier on every friction coefficient of contacts with the part (1 at the reference)."""
        return self.model.factor(self.relative_humidity, self.temperature, self.irradiance)

    @property
    def vector(self) -> np.ndarray:
        """(3,) ``[RH %, T degC, irradiance W/m^2]`` (gravity is the simulator's, not AE1's)."""
        return np.array([self.relative_humidity, self.temperature, self.irradiance], dtype=np.float64)

    @classmethod
    def from_vector(cls, vec: np.ndarray, gravity: float = 9.81) -> Environment:
        """Inverse of :attr:`vector`."""
        v = np.asarray(vec, dtype=np.float64).reshape(-1)
        if v.shape != (3,):
            raise InputError(f"environment vector must have 3 entries [RH, T, irradiance], got {v.shape}")
        return cls(float(v[0]), float(v[1]), float(v[2]), gravity)

    @classmethod
    def parse(cls, text: str) -> Environment:
        """From ``rh=50,t=20,irr=0,g=9.81`` (any subset; missing keys keep their defaults)."""
        keys = {"rh": "relative_humidity", "t": "temperature", "irr": "irradiance", "g": "gravity"}
        kwargs: dict[str, float] = {}
        items = [s.strip() for s in text.split(",") if s.strip()]
        if not items:
            raise InputError("empty environment: give e.g. rh=50,t=20,irr=0,g=9.81, or leave the option out")
        for item in items:
            key, sep, value = item.partition("=")
            if not sep or key.strip().lower() not in keys:
                raise InputError(f"bad environment item {item!r}: use rh=50,t=20,irr=0,g=9.81")
            name = keys[key.strip().lower()]
            if name in kwargs:
                raise InputError(f"environment key {key.strip()!r} is given twice in {text!r}: give each once")
            try:
                kwargs[name] = float(value)
            except ValueError:
                raise InputError(f"environment value {value!r} for {key} is not a number") from None
        return cls(**kwargs)

    def to_dict(self) -> dict[str, float]:
        """Flat JSON-ready form, units in the names."""
        values = (self.relative_humidity, self.temperature, self.irradiance)
        return {**dict(zip(ENVIRONMENT_NAMES, values, strict=True)), "gravity_m_s2": self.gravity,
                "friction_factor": self.friction_factor}
