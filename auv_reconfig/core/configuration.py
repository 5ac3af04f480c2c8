"""Propulsive configurations: what the optimiser searches and the supervisor applies.

A configuration is every thruster's orientation (azimuth, elevation), the
computed-torque gains per DOF and the body-fixed tracking point (seed paper,
Section 4: the GA's chromosome), plus the integral gains K_i of the control
law's integral action. The genome is that vector, flattened, except that K_i
enters as the ratio ρ = K_i / (K_p K_d) per DOF: the error dynamics
e⃛ + K_d ë + K_p ė + K_i e = 0 are stable exactly when K_i < K_p K_d (Routh),
so a genome with ρ < 1 never asks for an unstable loop, whatever its K_p, K_d.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NoReturn, Protocol

import numpy as np
from numpy.typing import ArrayLike

from .schema import ConfigError, Fields
from .thrusters import ThrusterSet

_CONFIG_FIELDS = {"azimuth_deg", "elevation_deg", "kp", "kd", "ki", "tracking_point",
                  "description"}
_SEARCH_FIELDS = {"kp", "kd", "ki_ratio", "tracking_point_min", "tracking_point_max"}
DEFAULT_KI_RATIO = (0.0, 0.5)  # genome bounds of K_i / (K_p K_d): half the Routh limit
GENOME_EXTRA = 21  # genes besides the 2N angles: kp, kd, ki ratio (6 each), r_p (3)
# Limits of a configuration wherever it comes from (a vehicle or configuration file, a
# Reconfigure request, the controller's parameters): gains 1/s^2, 1/s, 1/s^3 per DOF;
# the tracking point, m, each body FRD coordinate.
GAIN_LIMITS = {"kp": 100.0, "kd": 100.0, "ki": 1000.0}
TRACKING_POINT_LIMIT = 10.0
# rad: an angle this close to a thruster's bound is taken as the bound, wherever it comes
# from (a bound typed with four decimals, 1.5708 rad for 90 deg; a file's degrees).
ANGLE_TOLERANCE = 1e-4


class _VehicleLike(Protocol):
    """What this module reads of a ``vehicle.Vehicle`` (whose module imports this one)."""

    @property
    def name(self) -> str: ...

    @property
    def thrusters(self) -> ThrusterSet: ...

    @property
    def baseline_configuration(self) -> "PropulsionConfig": ...

    def configuration(self, name: str) -> "PropulsionConfig": ...


def unstable_integral(kp: ArrayLike, kd: ArrayLike, ki: ArrayLike) -> tuple[int, str] | None:
    """The first DOF whose integral gain is not below K_p K_d, and why: (i, reason), or None.

    The Routh limit of the integral loop (module docstring); ``ki`` 0 is the PD law.
    """
    kp, kd, ki = (np.asarray(v, dtype=float) for v in (kp, kd, ki))
    bad = np.flatnonzero((ki > 0) & (ki >= kp * kd))
    if not bad.size:
        return None
    i = int(bad[0])
    return i, (f"{ki[i]:g} must be below kp*kd = {kp[i] * kd[i]:g} (the stability limit of "
               "the integral loop)")


def genome_size(n_thrusters: int) -> int:
    """Genes of a configuration of ``n_thrusters`` thrusters."""
    return 2 * n_thrusters + GENOME_EXTRA


@dataclass(frozen=True)
class PropulsionConfig:
    """One propulsive configuration.

    Attributes
    ----------
    azimuth, elevation : ndarray (N,)
        Thruster angles, rad (see ``thrusters``).
    kp, kd : ndarray (6,)
        Computed-torque gains per DOF, 1/s^2 and 1/s.
    tracking_point : ndarray (3,)
        Body FRD point whose error is regulated, m.
    ki : ndarray (6,)
        Integral gains per DOF, 1/s^3 (0: the seed's PD computed torque).
    """

    name: str
    azimuth: np.ndarray
    elevation: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tracking_point: np.ndarray
    ki: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def to_vector(self) -> np.ndarray:
        """Flat genome (az..., el..., kp(6), kd(6), K_i/(K_p K_d) (6), r_p(3))."""
        return np.concatenate([self.azimuth, self.elevation, self.kp, self.kd,
                               ki_ratio(self.ki, self.kp, self.kd), self.tracking_point])

    @classmethod
    def from_vector(cls, x: ArrayLike, n_thrusters: int, name: str = "candidate"
                    ) -> "PropulsionConfig":
        """Inverse of ``to_vector``."""
        x = np.asarray(x, dtype=float)
        n = n_thrusters
        kp, kd = x[2 * n:2 * n + 6].copy(), x[2 * n + 6:2 * n + 12].copy()
        return cls(name=name, azimuth=x[:n].copy(), elevation=x[n:2 * n].copy(), kp=kp, kd=kd,
                   ki=x[2 * n + 12:2 * n + 18] * kp * kd,
                   tracking_point=x[2 * n + 18:2 * n + 21].copy())

    def renamed(self, name: str) -> "PropulsionConfig":
        """The same configuration under another name."""
        return replace(self, name=name)

    def to_dict(self) -> dict[str, list[float]]:
        """YAML-ready mapping in the vehicle file's units (degrees)."""
        return {
            "azimuth_deg": [round(float(v), 4) for v in np.degrees(self.azimuth)],
            "elevation_deg": [round(float(v), 4) for v in np.degrees(self.elevation)],
            "kp": [round(float(v), 6) for v in self.kp],
            "kd": [round(float(v), 6) for v in self.kd],
            "ki": [round(float(v), 6) for v in self.ki],
            "tracking_point": [round(float(v), 6) for v in self.tracking_point],
        }


def ki_ratio(ki: ArrayLike, kp: ArrayLike, kd: ArrayLike) -> np.ndarray:
    """K_i / (K_p K_d) per DOF (0 where K_p K_d = 0): the genome form of the integral gains."""
    den = np.asarray(kp, dtype=float) * np.asarray(kd, dtype=float)
    ki = np.asarray(ki, dtype=float)
    return np.divide(ki, den, out=np.zeros_like(ki), where=den > 0)


@dataclass(frozen=True)
class SearchBounds:
    """Box bounds of the genome, shape (2N + 21,) each."""

    lower: np.ndarray
    upper: np.ndarray

    @property
    def free(self) -> np.ndarray:
        """Mask of genes whose range is not a single value."""
        return self.upper > self.lower

    def contains(self, x: np.ndarray, tol: float = 1e-9) -> bool:
        """True when genome ``x`` lies inside the bounds."""
        return bool(np.all(x >= self.lower - tol) and np.all(x <= self.upper + tol))


def load_configuration(f: Fields, thrusters: ThrusterSet, name: str = "configuration"
                       ) -> PropulsionConfig:
    """Read one configuration mapping; angles in degrees must lie within thruster bounds."""
    f.reject_unknown(_CONFIG_FIELDS)
    n = thrusters.n
    az_deg = f.vector("azimuth_deg", n, lo=-180.0, hi=180.0)
    el_deg = f.vector("elevation_deg", n, lo=-180.0, hi=180.0)
    # Checked in the file's degrees, so the message quotes the value as written.
    for key, values, lo, hi in (("azimuth_deg", az_deg, thrusters.az_min, thrusters.az_max),
                                ("elevation_deg", el_deg, thrusters.el_min, thrusters.el_max)):
        tol = math.degrees(ANGLE_TOLERANCE)
        for i, (v, a, b) in enumerate(zip(values, np.degrees(lo), np.degrees(hi), strict=True)):
            if not a - tol <= v <= b + tol:
                raise f.error(f"{key}[{i}]", f"outside the bounds of thruster "
                              f"{thrusters.names[i]} [{a:g}, {b:g}]", v)
    az = np.clip(np.radians(az_deg), thrusters.az_min, thrusters.az_max)
    el = np.clip(np.radians(el_deg), thrusters.el_min, thrusters.el_max)
    kp = np.array(f.vector("kp", 6, lo=0.0, hi=GAIN_LIMITS["kp"]))
    kd = np.array(f.vector("kd", 6, lo=0.0, hi=GAIN_LIMITS["kd"]))
    ki = np.array(f.vector("ki", 6, default=[0.0] * 6, lo=0.0, hi=GAIN_LIMITS["ki"]))
    unstable = unstable_integral(kp, kd, ki)
    if unstable is not None:
        raise f.error(f"ki[{unstable[0]}]", unstable[1])
    return PropulsionConfig(
        name=name, azimuth=az, elevation=el, kp=kp, kd=kd, ki=ki,
        tracking_point=np.array(f.vector("tracking_point", 3, lo=-TRACKING_POINT_LIMIT,
                                         hi=TRACKING_POINT_LIMIT)),
    )


def load_search_bounds(f: Fields, thrusters: ThrusterSet) -> SearchBounds:
    """Genome bounds: thruster angle bounds plus the ``search`` block of the vehicle file."""
    f.reject_unknown(_SEARCH_FIELDS)
    parts = {}
    for key, default, top in (("kp", None, GAIN_LIMITS["kp"]), ("kd", None, GAIN_LIMITS["kd"]),
                              ("ki_ratio", DEFAULT_KI_RATIO, 0.99)):
        lo, hi = (f.vector(key, 2, lo=0.0, hi=top) if default is None
                  else f.vector(key, 2, list(default), lo=0.0, hi=top))
        if lo > hi:
            raise f.error(key, "min must not exceed max", [lo, hi])
        parts[key] = (np.full(6, lo), np.full(6, hi))
    ki_top = parts["kp"][1][0] * parts["kd"][1][0] * parts["ki_ratio"][1][0]
    if ki_top > GAIN_LIMITS["ki"]:
        raise f.error("ki_ratio", f"with the kp and kd maxima allows ki up to {ki_top:g}, "
                      f"above the limit {GAIN_LIMITS['ki']:g}",
                      f.raw("ki_ratio", list(DEFAULT_KI_RATIO)))
    limit = TRACKING_POINT_LIMIT
    r_lo = np.array(f.vector("tracking_point_min", 3, lo=-limit, hi=limit))
    r_hi = np.array(f.vector("tracking_point_max", 3, lo=-limit, hi=limit))
    if np.any(r_lo > r_hi):
        raise f.error("tracking_point_min", "must not exceed tracking_point_max",
                      [list(r_lo), list(r_hi)])
    lower = np.concatenate([thrusters.az_min, thrusters.el_min, parts["kp"][0],
                            parts["kd"][0], parts["ki_ratio"][0], r_lo])
    upper = np.concatenate([thrusters.az_max, thrusters.el_max, parts["kp"][1],
                            parts["kd"][1], parts["ki_ratio"][1], r_hi])
    return SearchBounds(lower=lower, upper=upper)


def check_configuration(config: PropulsionConfig, vehicle: _VehicleLike, source: str | Path = "",
                        prefix: str = "") -> PropulsionConfig:
    """``config`` if it fits ``vehicle``, its angles within ANGLE_TOLERANCE of a bound on it.

    The one check of a configuration from anywhere (a plan, a Reconfigure request,
    the controller's gains): thruster count, finiteness, angle bounds, gain limits,
    the tracking point's box and the integral loop's stability. Raises ConfigError
    (a ValueError) naming ``source`` and the field as ``<prefix><field>[i]``.
    """
    t = vehicle.thrusters

    def fail(key: str, message: str) -> NoReturn:
        raise ConfigError(source, f"{prefix}{key}", message)

    az, el = (np.array(getattr(config, k), dtype=float) for k in ("azimuth", "elevation"))
    kp, kd, ki = (np.array(getattr(config, k), dtype=float) for k in ("kp", "kd", "ki"))
    rp = np.array(config.tracking_point, dtype=float)
    for key, value in (("azimuth", az), ("elevation", el)):
        if value.shape != (t.n,):
            fail(key, f"needs {t.n} angles for vehicle {vehicle.name} ({', '.join(t.names)}), "
                      f"got {value.size}")
    for key, value in (("azimuth", az), ("elevation", el), ("kp", kp), ("kd", kd),
                       ("ki", ki), ("tracking_point", rp)):
        if not np.all(np.isfinite(value)):
            fail(key, f"must be finite, got {value.tolist()}")
    for key, value, lo, hi in (("azimuth", az, t.az_min, t.az_max),
                               ("elevation", el, t.el_min, t.el_max)):
        bad = np.flatnonzero((value < lo - ANGLE_TOLERANCE) | (value > hi + ANGLE_TOLERANCE))
        if bad.size:
            i = int(bad[0])
            fail(f"{key}[{i}]",
                 f"{value[i]:.7g} rad ({math.degrees(value[i]):.4f} deg) is outside the bounds "
                 f"of thruster {t.names[i]} [{lo[i]:.7g}, {hi[i]:.7g}] rad "
                 f"([{math.degrees(lo[i]):g}, {math.degrees(hi[i]):g}] deg)")
        np.clip(value, lo, hi, out=value)
    for key, value in (("kp", kp), ("kd", kd), ("ki", ki)):
        if value.shape != (6,):
            fail(key, f"needs 6 gains, got {value.size}")
        if np.any(value < 0) or np.any(value > GAIN_LIMITS[key]):
            fail(key, f"gains must be in [0, {GAIN_LIMITS[key]:g}], got {value.tolist()}")
    if rp.shape != (3,) or np.any(np.abs(rp) > TRACKING_POINT_LIMIT):
        fail("tracking_point", f"must be within ±{TRACKING_POINT_LIMIT:g} m (3 coordinates), "
                               f"got {rp.tolist()}")
    unstable = unstable_integral(kp, kd, ki)
    if unstable is not None:
        fail(f"ki[{unstable[0]}]", unstable[1])
    return replace(config, azimuth=az, elevation=el, kp=kp, kd=kd, ki=ki, tracking_point=rp)


_FILE_FIELDS = _CONFIG_FIELDS | {"name", "vehicle", "task", "fitness", "created_by"}


def load_configuration_file(path: str | Path, vehicle: _VehicleLike) -> PropulsionConfig:
    """Read a configuration YAML (as ``auv-reconfig optimize`` writes) for ``vehicle``."""
    from .schema import load_yaml

    f = Fields(load_yaml(path), path)
    f.reject_unknown(_FILE_FIELDS)
    if f.has("vehicle") and f.str("vehicle") != vehicle.name:
        raise f.error("vehicle", f"was optimised for another vehicle, not {vehicle.name!r}",
                      f.raw("vehicle"))
    name = f.str("name", str(path))
    sub = Fields({k: v for k, v in f.data.items() if k in _CONFIG_FIELDS}, path)
    return load_configuration(sub, vehicle.thrusters, name=name)


def configuration_document(config: PropulsionConfig, vehicle: _VehicleLike,
                           task: str | None = None,
                           fitness: Mapping[str, float | bool] | None = None
                           ) -> dict[str, Any]:
    """Mapping to write as a configuration YAML that ``load_configuration_file`` reads."""
    doc: dict[str, Any] = {"name": config.name, "vehicle": vehicle.name}
    if task is not None:
        doc["task"] = task
    doc.update(config.to_dict())
    if fitness is not None:
        doc["fitness"] = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v))
                          for k, v in fitness.items()}
    return doc


def resolve_configuration(vehicle: _VehicleLike, spec: str) -> PropulsionConfig:
    """The configuration ``spec`` names: '' the baseline, a ``.yaml`` path a file, else a name.

    Lets a node start from a configuration that ``auv-reconfig optimize`` wrote.
    """
    if not spec:
        return vehicle.baseline_configuration
    if str(spec).endswith((".yaml", ".yml")):
        return load_configuration_file(spec, vehicle)
    return vehicle.configuration(spec)


def config_to_dict(config: PropulsionConfig) -> dict[str, Any]:
    """JSON-ready dict of a core configuration, radians and degrees."""
    return {"name": config.name,
            "azimuth": [float(v) for v in config.azimuth],
            "elevation": [float(v) for v in config.elevation],
            "azimuth_deg": [round(math.degrees(v), 3) for v in config.azimuth],
            "elevation_deg": [round(math.degrees(v), 3) for v in config.elevation],
            "kp": [float(v) for v in config.kp], "kd": [float(v) for v in config.kd],
            "ki": [float(v) for v in config.ki],
            "tracking_point": [float(v) for v in config.tracking_point]}


def config_from_dict(d: Mapping[str, Any]) -> PropulsionConfig:
    """Inverse of ``config_to_dict``."""
    return PropulsionConfig(name=d["name"], azimuth=np.array(d["azimuth"]),
                            elevation=np.array(d["elevation"]), kp=np.array(d["kp"]),
                            kd=np.array(d["kd"]), ki=np.array(d.get("ki", [0.0] * 6)),
                            tracking_point=np.array(d["tracking_point"]))
