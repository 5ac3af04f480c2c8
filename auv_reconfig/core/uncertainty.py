"""Truth and nominal: how far the real vehicle may be from the model its controller uses.

The vehicle file gives the nominal model; its ``uncertainty:`` block says how
far the truth may be from it::

    uncertainty:
      added_mass: 0.2            # ± relative, each DOF independently
      linear_damping: 0.2        # ± relative, each DOF
      quadratic_damping: 0.2     # ± relative, each DOF
      mass: 0.05                 # ± relative, mass and inertia together (the displaced
                                 #   volume follows: a vehicle is trimmed, whatever it weighs)
      thrust_coefficient: 0.1    # ± relative, each thruster
      current_error: [0.1, 0.1, 0.0]   # m/s, ± per NED axis: error of the current estimate
      sensor_noise:              # σ of white measurement noise at the control rate
        position: 0.01           # m
        attitude_deg: 0.2
        velocity: 0.01           # m/s
        angular_rate_deg: 0.2

Beside it a ``stress:`` block (``load_stress``) describes plants *beyond* the
design block, for testing only: the same fields, each at least as wide as the
design block's, plus factor ranges on the actuators' dynamics that no search
varies::

    stress:
      added_mass: 0.3            # ± relative, as above (each >= the uncertainty block's)
      ...
      current_error: [0.2, 0.2, 0.0]
      sensor_noise: {position: 0.02, attitude_deg: 0.4, velocity: 0.02, angular_rate_deg: 0.4}
      thrust_time_constant: [0.5, 2.0]   # factor range on the thrust lag's time constant
      servo_rate: [0.25, 1.0]            # factor range on the servos' rate limit

A ``Perturbation`` is one truth plant inside that block (factors on the nominal
parameters, a current error, a noise seed); an ``Ensemble`` is K of them,
drawn from a seed (common random numbers: every candidate of one optimiser
request meets the same K plants, so the search stays deterministic). The plant
integrates the truth; the controller, the allocator and the optimiser's
candidate model keep the nominal parameters and the task's planned current.
"""

import dataclasses
import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from .kernels import Truth
from .packs import plant_params, stack_plants
from .schema import Fields
from .settings import SAMPLING
from .tasks import Task
from .thrusters import ThrusterSet

_GROUPS = ("added_mass", "linear_damping", "quadratic_damping", "mass", "thrust_coefficient")
_FIELDS = set(_GROUPS) | {"current_error", "sensor_noise", "description"}
_NOISE_FIELDS = {"position", "attitude_deg", "velocity", "angular_rate_deg"}
_NOISE_STREAM = 0x5E45  # SeedSequence spawn key of the noise stream, apart from the draws'
_DRAW_STREAM = 0xD2A


class _VehicleModel(Protocol):
    """What this module reads of a ``vehicle.Vehicle`` (a frozen dataclass).

    A protocol, not ``Vehicle`` itself: ``vehicle`` imports this module, so this one
    cannot import it back (no import circle).
    """

    __dataclass_fields__: ClassVar[dict[str, Any]]

    @property
    def added_mass(self) -> np.ndarray: ...
    @property
    def d_lin(self) -> np.ndarray: ...
    @property
    def d_quad(self) -> np.ndarray: ...
    @property
    def m(self) -> float: ...
    @property
    def inertia(self) -> np.ndarray: ...
    @property
    def volume(self) -> float: ...
    @property
    def thrusters(self) -> ThrusterSet: ...
    @property
    def uncertainty(self) -> "Uncertainty": ...


_VehicleT = TypeVar("_VehicleT", bound=_VehicleModel)


@dataclass(frozen=True)
class SensorNoise:
    """σ of the white measurement noise on (η, ν), at the control rate."""

    position: float = 0.0  # m
    attitude: float = 0.0  # rad
    velocity: float = 0.0  # m/s
    angular_rate: float = 0.0  # rad/s

    @property
    def sigma(self) -> np.ndarray:
        """σ per state (12,): x y z φ θ ψ u v w p q r."""
        return np.repeat([self.position, self.attitude, self.velocity, self.angular_rate], 3)

    @property
    def any(self) -> bool:
        """True when some σ is > 0."""
        return bool(np.any(self.sigma > 0))


@dataclass(frozen=True)
class Uncertainty:
    """The ``uncertainty:`` block: half-widths of the truth's box around the nominal model."""

    added_mass: float = 0.0
    linear_damping: float = 0.0
    quadratic_damping: float = 0.0
    mass: float = 0.0
    thrust_coefficient: float = 0.0
    current_error: tuple[float, ...] = (0.0, 0.0, 0.0)  # m/s per NED axis
    sensor_noise: SensorNoise = SensorNoise()

    @property
    def any(self) -> bool:
        """True when the block allows any difference between truth and nominal."""
        return bool(any(getattr(self, g) > 0 for g in _GROUPS)
                    or np.any(np.asarray(self.current_error) > 0) or self.sensor_noise.any)


@dataclass(frozen=True)
class Stress:
    """The ``stress:`` block: plants beyond the design block (module docstring).

    ``block`` has the uncertainty block's fields (each half-width at least the
    design block's); ``time_constant`` and ``servo_rate`` are (low, high) factor
    ranges on the thrust lag's time constant and on the servos' rate limit.
    """

    block: Uncertainty = Uncertainty()
    time_constant: tuple[float, float] = (1.0, 1.0)
    servo_rate: tuple[float, float] = (1.0, 1.0)


_STRESS_FIELDS = _FIELDS | {"thrust_time_constant", "servo_rate"}


def load_uncertainty(f: Fields) -> Uncertainty:
    """Read a vehicle file's ``uncertainty`` block (a ``schema.Fields`` view)."""
    f.reject_unknown(_FIELDS)
    return _load_block(f)


def load_stress(f: Fields, design: Uncertainty) -> Stress | None:
    """Read a vehicle file's ``stress`` block (a ``schema.Fields`` view); None when absent.

    ``design`` is the vehicle's uncertainty block: every half-width of the stress
    block must be at least its own (ValueError naming the field otherwise).
    """
    if not f.data:
        return None
    f.reject_unknown(_STRESS_FIELDS)
    block = _load_block(f)
    for g in _GROUPS:
        if getattr(block, g) < getattr(design, g):
            raise f.error(g, f"must be at least the uncertainty block's ±{getattr(design, g):g} "
                          "(the stress set lies beyond the design block)", getattr(block, g))
    if np.any(np.asarray(block.current_error) < np.asarray(design.current_error)):
        raise f.error("current_error", "must be at least the uncertainty block's "
                      f"{list(design.current_error)} m/s on each axis",
                      list(block.current_error))
    for name in ("position", "attitude", "velocity", "angular_rate"):
        if getattr(block.sensor_noise, name) < getattr(design.sensor_noise, name):
            key = name + ("_deg" if name in ("attitude", "angular_rate") else "")
            raise f.error(f"sensor_noise.{key}", "must be at least the uncertainty block's",
                          f.sub("sensor_noise").raw(key, 0.0))
    ranges = {}
    for key, hi in (("thrust_time_constant", 20.0), ("servo_rate", 100.0)):
        lo_f, hi_f = f.vector(key, 2, (1.0, 1.0), lo=0.01, hi=hi)
        if lo_f > hi_f:
            raise f.error(key, "needs [low, high] factors with low <= high", [lo_f, hi_f])
        ranges[key] = (lo_f, hi_f)
    return Stress(block=block, time_constant=ranges["thrust_time_constant"],
                  servo_rate=ranges["servo_rate"])


def _load_block(f):
    """An Uncertainty from the fields of ``f`` (unknown fields already rejected)."""
    values = {g: f.float(g, 0.0, lo=0.0, hi=0.9) for g in _GROUPS}
    values["current_error"] = f.vector("current_error", 3, (0.0, 0.0, 0.0), lo=0.0, hi=2.0)
    n = f.sub("sensor_noise", {})
    n.reject_unknown(_NOISE_FIELDS)
    values["sensor_noise"] = SensorNoise(
        position=n.float("position", 0.0, lo=0.0, hi=1.0),
        attitude=math.radians(n.float("attitude_deg", 0.0, lo=0.0, hi=10.0)),
        velocity=n.float("velocity", 0.0, lo=0.0, hi=1.0),
        angular_rate=math.radians(n.float("angular_rate_deg", 0.0, lo=0.0, hi=20.0)))
    return Uncertainty(**values)


@dataclass(frozen=True)
class Perturbation:
    """One truth plant: factors on the nominal parameters, a current error, a noise seed.

    ``added_mass``, ``linear_damping``, ``quadratic_damping`` (6,) and ``thrust``
    (N,) multiply the nominal values, ``mass`` scales mass, inertia and
    displaced volume together; ``current_error`` (3,) m/s is added to the
    planned current to give the true one; ``noise_seed`` < 0 means exact sensors.
    ``time_constant`` multiplies the thrust lag's time constant and ``servo_rate``
    the orientation servos' rate limit (the stress set varies them; the
    uncertainty block does not).
    """

    added_mass: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    mass: float
    thrust: np.ndarray
    current_error: np.ndarray
    noise_seed: int = -1
    time_constant: float = 1.0
    servo_rate: float = 1.0

    @classmethod
    def nominal(cls, n_thrusters: int) -> "Perturbation":
        """The truth equal to the nominal model, exact sensors."""
        return cls(np.ones(6), np.ones(6), np.ones(6), 1.0, np.ones(n_thrusters), np.zeros(3))

    @classmethod
    def from_factors(cls, n_thrusters: int, added_mass: ArrayLike = 1.0,
                     linear_damping: ArrayLike = 1.0, quadratic_damping: ArrayLike = 1.0,
                     mass: float = 1.0, thrust: ArrayLike = 1.0,
                     current_error: ArrayLike = (0, 0, 0), noise_seed: int = -1,
                     time_constant: float = 1.0, servo_rate: float = 1.0) -> "Perturbation":
        """A perturbation from scalar (or per-DOF / per-thruster) factors; ValueError if bad."""
        def vec(name, value, size, lo=0.05, hi=20.0):
            a = np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()
            if not np.all(np.isfinite(a)) or np.any(a < lo) or np.any(a > hi):
                raise ValueError(f"{name}: factors must lie in [{lo}, {hi}], got {a.tolist()}")
            return a

        err = np.asarray(current_error, dtype=float)
        if err.shape != (3,) or not np.all(np.isfinite(err)) or np.any(np.abs(err) > 3.0):
            raise ValueError(f"current_error: needs 3 numbers within ±3 m/s, got "
                             f"{np.ravel(err).tolist()}")
        return cls(vec("added_mass", added_mass, 6), vec("linear_damping", linear_damping, 6),
                   vec("quadratic_damping", quadratic_damping, 6),
                   float(vec("mass", mass, 1, 0.5, 2.0)[0]),
                   vec("thrust", thrust, n_thrusters, 0.0, 2.0), err, int(noise_seed),
                   float(vec("time_constant", time_constant, 1, 0.05, 20.0)[0]),
                   float(vec("servo_rate", servo_rate, 1, 0.01, 100.0)[0]))

    @property
    def is_nominal(self) -> bool:
        """True when this truth is the nominal model with exact sensors."""
        return (all(np.all(getattr(self, g) == 1.0) for g in ("added_mass", "linear_damping",
                                                              "quadratic_damping", "thrust"))
                and self.mass == 1.0 and not np.any(self.current_error) and self.noise_seed < 0
                and self.time_constant == 1.0 and self.servo_rate == 1.0)

    def apply(self, vehicle: _VehicleT) -> _VehicleT:
        """The truth Vehicle: ``vehicle`` with this perturbation's parameters."""
        return dataclasses.replace(
            vehicle, added_mass=vehicle.added_mass * self.added_mass,
            d_lin=vehicle.d_lin * self.linear_damping,
            d_quad=vehicle.d_quad * self.quadratic_damping,
            m=vehicle.m * self.mass, inertia=vehicle.inertia * self.mass,
            volume=vehicle.volume * self.mass)

    def describe(self) -> str:
        """A short text of the factors (for logs and tables)."""
        def f(a):
            a = np.atleast_1d(a)
            return f"{a[0]:.2f}" if np.all(a == a[0]) else "[" + ",".join(f"{v:.2f}" for v in a) \
                + "]"
        return (f"added mass x{f(self.added_mass)}, damping x{f(self.linear_damping)}/"
                f"{f(self.quadratic_damping)}, mass x{self.mass:.2f}, thrust x{f(self.thrust)}, "
                f"current error {np.round(self.current_error, 3).tolist()} m/s"
                + (f", thrust lag x{self.time_constant:.2f}" if self.time_constant != 1.0
                   else "")
                + (f", servo rate x{self.servo_rate:.2f}" if self.servo_rate != 1.0 else "")
                + (", noisy sensors" if self.noise_seed >= 0 else ""))

    def to_dict(self) -> dict[str, int | float | list[float]]:
        """JSON-ready mapping."""
        return {"added_mass": self.added_mass.tolist(),
                "linear_damping": self.linear_damping.tolist(),
                "quadratic_damping": self.quadratic_damping.tolist(), "mass": self.mass,
                "thrust": self.thrust.tolist(), "current_error": self.current_error.tolist(),
                "noise_seed": self.noise_seed, "time_constant": self.time_constant,
                "servo_rate": self.servo_rate}


def draw(uncertainty: Uncertainty, n_thrusters: int, rng: np.random.Generator,
         sampling: str = "uniform", noise: bool = True,
         unit: np.ndarray | None = None) -> Perturbation:
    """One Perturbation inside ``uncertainty``; ``rng`` a numpy Generator.

    ``uniform``: every factor uniform in its range, independently per DOF and
    thruster; ``corners``: each group at one end of its range (one sign per group),
    each current-error component at ±its bound. ``unit`` (dimension ``UNIT_DIM``),
    when given, supplies the uniform numbers in [−1, 1] instead of ``rng`` (a
    Latin-hypercube row).
    """
    u = uncertainty
    cursor = [0]

    def uniform(size):
        if unit is None:
            return rng.uniform(-1.0, 1.0, size)
        out = np.asarray(unit[cursor[0]:cursor[0] + size], dtype=float)
        cursor[0] += size
        return out

    def factor(r, size):
        if sampling == "corners":
            return np.full(size, 1.0 + r * rng.choice((-1.0, 1.0)))
        return 1.0 + r * uniform(size)

    am = factor(u.added_mass, 6)
    dl = factor(u.linear_damping, 6)
    dq = factor(u.quadratic_damping, 6)
    mass = float(factor(u.mass, 1)[0])
    thrust = factor(u.thrust_coefficient, n_thrusters)
    bound = np.asarray(u.current_error, dtype=float)
    if sampling == "corners":
        err = bound * rng.choice((-1.0, 1.0), 3)
    else:
        err = bound * uniform(3)
    seed = int(rng.integers(0, 2**31 - 1)) if noise and u.sensor_noise.any else -1
    return Perturbation(am, dl, dq, mass, thrust, err, seed)


def unit_dim(n_thrusters: int) -> int:
    """How many uniform numbers one draw takes: 6 + 6 + 6 + 1 + N + 3."""
    return 22 + n_thrusters


def corners(uncertainty: Uncertainty, n_thrusters: int) -> list[Perturbation]:
    """Every corner of the block (each group and current axis at ±its bound), exact sensors."""
    u = uncertainty
    axes = [g for g in _GROUPS if getattr(u, g) > 0]
    cur = [i for i in range(3) if u.current_error[i] > 0]
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(axes) + len(cur)):
        kw = {("thrust" if g == "thrust_coefficient" else g): 1.0 + s * getattr(u, g)
              for g, s in zip(axes, signs[:len(axes)], strict=True)}
        err = np.zeros(3)
        for i, s in zip(cur, signs[len(axes):], strict=True):
            err[i] = s * u.current_error[i]
        out.append(Perturbation.from_factors(n_thrusters, current_error=err, **kw))
    return out


@dataclass(frozen=True)
class Ensemble:
    """K truth plants (and their sensor noise) every candidate of a request is flown on."""

    members: tuple[Perturbation, ...]
    noise: SensorNoise = SensorNoise()
    seed: int = 0
    sampling: str = "uniform"

    @property
    def size(self) -> int:
        """K, the number of members."""
        return len(self.members)

    @classmethod
    def nominal(cls, n_thrusters: int) -> "Ensemble":
        """The one-member ensemble of the nominal model: today's scoring."""
        return cls((Perturbation.nominal(n_thrusters),))

    @classmethod
    def draw(cls, vehicle: _VehicleModel, size: int, seed: int,
             sampling: str = "lhs") -> "Ensemble":
        """``size`` members drawn from ``vehicle.uncertainty`` with ``seed``; size 1: nominal.

        The draws come from their own stream of ``seed`` (not the GA's), so the
        same seed gives the same plants whatever the search does.
        """
        n = vehicle.thrusters.n
        if sampling not in SAMPLING:
            raise ValueError(f"sampling: must be one of {', '.join(SAMPLING)}, got {sampling!r}")
        if size <= 1:
            return cls.nominal(n)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), _DRAW_STREAM]))
        if sampling == "lhs":
            # Latin hypercube: every factor's range cut in ``size`` strata, one member in
            # each, so the K members span every factor from one end to the other.
            dim = unit_dim(n)
            strata = (rng.permuted(np.tile(np.arange(size), (dim, 1)), axis=1).T
                      + rng.uniform(size=(size, dim))) / size
            members = tuple(draw(vehicle.uncertainty, n, rng, "uniform",
                                 unit=2.0 * strata[k] - 1.0) for k in range(size))
        else:
            # "mixed": even members at a random corner of the block, odd ones inside it.
            kinds = [("corners" if k % 2 == 0 else "uniform") if sampling == "mixed"
                     else sampling for k in range(size)]
            members = tuple(draw(vehicle.uncertainty, n, rng, kind) for kind in kinds)
        return cls(members, vehicle.uncertainty.sensor_noise, int(seed), sampling)

    @classmethod
    def of(cls, members: Iterable[Perturbation],
           noise: SensorNoise = SensorNoise()) -> "Ensemble":
        """An ensemble of given perturbations (e.g. ``corners``)."""
        return cls(tuple(members), noise)

    def truth(self, vehicle: _VehicleModel, task: Task) -> Truth:
        """The kernels' Truth of these members for ``task``: plants, true currents, noise."""
        plants = stack_plants([plant_params(p.apply(vehicle)) for p in self.members])
        v_c = np.ascontiguousarray([np.asarray(task.current, dtype=float) + p.current_error
                                    for p in self.members])
        noisy = self.noise.any and any(p.noise_seed >= 0 for p in self.members)
        steps = task.steps if noisy else 0
        noise = np.zeros((self.size, steps, 12))
        if noisy:
            sigma = self.noise.sigma
            for k, p in enumerate(self.members):
                if p.noise_seed >= 0:
                    rng = np.random.default_rng(np.random.SeedSequence([p.noise_seed,
                                                                        _NOISE_STREAM]))
                    noise[k] = rng.standard_normal((steps, 12)) * sigma
        t = vehicle.thrusters
        tau_t = np.array([t.time_constant * p.time_constant for p in self.members])
        servo_rate = np.array([t.max_rate * p.servo_rate for p in self.members])
        return Truth(plant=plants, v_c=v_c, noise=noise, tau_t=tau_t, servo_rate=servo_rate)

    def thrust_factors(self) -> np.ndarray:
        """(K, N) thrust-coefficient factors of the members."""
        return np.array([p.thrust for p in self.members])


def drawn_truth(vehicle: _VehicleModel, seed: int, noise_seed: int = -1) -> Perturbation:
    """The truth plant ``seed`` draws from ``vehicle.uncertainty`` (uniform inside the block).

    The simulator's ``perturbation_seed`` and ``auv-reconfig simulate --perturb
    seed=N`` both come here, so the same seed is the same plant everywhere.
    """
    truth = draw(vehicle.uncertainty, vehicle.thrusters.n, np.random.default_rng(int(seed)),
                 noise=False)
    return dataclasses.replace(truth, noise_seed=int(noise_seed))


_SPEC_KEYS = ("seed", "added_mass", "linear_damping", "quadratic_damping", "damping", "mass",
              "thrust", "current_error", "noise")


def parse_perturbation(text: str, vehicle: _VehicleModel) -> Perturbation:
    """A truth plant from the command line's ``--perturb`` text; ValueError naming the key.

    ``seed=3`` draws one from the vehicle's uncertainty block; otherwise
    comma-separated factors, e.g. ``added_mass=1.2,damping=0.8,thrust=0.95,
    current_error=0.1:-0.05:0`` (``damping`` sets linear and quadratic). ``noise``
    or ``noise=<seed>`` adds the block's sensor noise.
    """
    values: dict[str, str | None] = {}
    value: str | None  # a key's text after "=" (None: no "=")
    for item in str(text).split(","):
        if not item.strip():
            continue
        key, eq, value = item.strip().partition("=")
        if key not in _SPEC_KEYS:
            raise ValueError(f"--perturb: unknown key {key!r} (keys: {', '.join(_SPEC_KEYS)})")
        values[key] = value if eq else None
    noise = -1
    if "noise" in values:
        noise = _spec_int("noise", values.pop("noise") or "0")
    if "seed" in values:
        if values.keys() - {"seed"}:
            raise ValueError("--perturb: seed=N draws the whole truth; give it alone (plus noise)")
        return drawn_truth(vehicle, _spec_int("seed", values["seed"]), noise)
    kw: dict[str, Any] = {}  # keyword arguments of Perturbation.from_factors
    for key, value in values.items():
        if value is None:
            raise ValueError(f"--perturb: {key} needs a value ({key}=...)")
        if key == "current_error":
            parts = value.split(":")
            if len(parts) != 3:
                raise ValueError(f"--perturb: current_error needs north:east:down m/s, got "
                                 f"{value!r}")
            kw[key] = [_spec_float(key, v) for v in parts]
        elif key == "damping":
            kw["linear_damping"] = kw["quadratic_damping"] = _spec_float(key, value)
        else:
            kw[key] = _spec_float(key, value)
    try:
        return Perturbation.from_factors(vehicle.thrusters.n, noise_seed=noise, **kw)
    except ValueError as exc:
        raise ValueError(f"--perturb: {exc}") from None


def _spec_float(key, value):
    try:
        v = float(value)
    except ValueError:
        raise ValueError(f"--perturb: {key} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"--perturb: {key} must be finite, got {value!r}")
    return v


def _spec_int(key, value):
    """A seed: an integer in [0, 2**32 - 1] (numpy's seeds are non-negative)."""
    try:
        v = int(value)
    except ValueError:
        raise ValueError(f"--perturb: {key} must be an integer, got {value!r}") from None
    if not 0 <= v <= 2**32 - 1:
        raise ValueError(f"--perturb: {key} must be in [0, {2**32 - 1}], got {value!r}")
    return v


def simulator_parameters(perturbation: Perturbation
                         ) -> dict[str, int | float | bool | list[float]]:
    """The simulator node's parameters that make its truth ``perturbation``."""
    return {"perturbation_seed": -1,
            "truth_added_mass": [float(v) for v in perturbation.added_mass],
            "truth_linear_damping": [float(v) for v in perturbation.linear_damping],
            "truth_quadratic_damping": [float(v) for v in perturbation.quadratic_damping],
            "truth_mass": float(perturbation.mass),
            "truth_thrust": [float(v) for v in perturbation.thrust],
            "current_error": [float(v) for v in perturbation.current_error],
            "sensor_noise": perturbation.noise_seed >= 0,
            "noise_seed": max(perturbation.noise_seed, 0)}
