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
from dataclasses import dataclass, field, replace

import numpy as np

from .schema import ConfigError, Fields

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


def genome_size(n_thrusters):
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

    def to_vector(self):
        """Flat genome (az..., el..., kp(6), kd(6), K_i/(K_p K_d) (6), r_p(3))."""
        return np.concatenate([self.azimuth, self.elevation, self.kp, self.kd,
                               ki_ratio(self.ki, self.kp, self.kd), self.tracking_point])

    @classmethod
    def from_vector(cls, x, n_thrusters, name="candidate"):
        """Inverse of ``to_vector``."""
        x = np.asarray(x, dtype=float)
        n = n_thrusters
        kp, kd = x[2 * n:2 * n + 6].copy(), x[2 * n + 6:2 * n + 12].copy()
        return cls(name=name, azimuth=x[:n].copy(), elevation=x[n:2 * n].copy(), kp=kp, kd=kd,
                   ki=x[2 * n + 12:2 * n + 18] * kp * kd,
                   tracking_point=x[2 * n + 18:2 * n + 21].copy())

    def renamed(self, name):
        """The same configuration under another name."""
        return replace(self, name=name)

    def to_dict(self):
        """YAML-ready mapping in the vehicle file's units (degrees)."""
        return {
            "azimuth_deg": [round(float(v), 4) for v in np.degrees(self.azimuth)],
            "elevation_deg": [round(float(v), 4) for v in np.degrees(self.elevation)],
            "kp": [round(float(v), 6) for v in self.kp],
            "kd": [round(float(v), 6) for v in self.kd],
            "ki": [round(float(v), 6) for v in self.ki],
            "tracking_point": [round(float(v), 6) for v in self.tracking_point],
        }


def ki_ratio(ki, kp, kd):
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
    def free(self):
        """Mask of genes whose range is not a single value."""
        return self.upper > self.lower

    def contains(self, x, tol=1e-9):
        """True when genome ``x`` lies inside the bounds."""
        return bool(np.all(x >= self.lower - tol) and np.all(x <= self.upper + tol))


def load_configuration(f: Fields, thrusters, name="configuration"):
    """Read one configuration mapping; angles in degrees must lie within thruster bounds."""
    f.reject_unknown(_CONFIG_FIELDS)
    n = thrusters.n
    az_deg = f.vector("azimuth_deg", n, lo=-180.0, hi=180.0)
    el_deg = f.vector("elevation_deg", n, lo=-180.0, hi=180.0)
    # Checked in the file's degrees, so the message quotes the value as written.
    for key, values, lo, hi in (("azimuth_deg", az_deg, thrusters.az_min, thrusters.az_max),
                                ("elevation_deg", el_deg, thrusters.el_min, thrusters.el_max)):
        for i, (v, a, b) in enumerate(zip(values, np.degrees(lo), np.degrees(hi), strict=True)):
            if not a - 1e-7 <= v <= b + 1e-7:
                raise f.error(f"{key}[{i}]", f"outside the bounds of thruster "
                              f"{thrusters.names[i]} [{a:g}, {b:g}]", v)
    az, el = np.radians(az_deg), np.radians(el_deg)
    kp = np.array(f.vector("kp", 6, lo=0.0, hi=GAIN_LIMITS["kp"]))
    kd = np.array(f.vector("kd", 6, lo=0.0, hi=GAIN_LIMITS["kd"]))
    ki = np.array(f.vector("ki", 6, default=[0.0] * 6, lo=0.0, hi=GAIN_LIMITS["ki"]))
    bad = np.flatnonzero((ki > 0) & (ki >= kp * kd))
    if bad.size:
        i = int(bad[0])
        raise f.error(f"ki[{i}]", f"must be below kp*kd = {kp[i] * kd[i]:g} (the stability "
                      "limit of the integral loop)", float(ki[i]))
    return PropulsionConfig(
        name=name, azimuth=az, elevation=el, kp=kp, kd=kd, ki=ki,
        tracking_point=np.array(f.vector("tracking_point", 3, lo=-TRACKING_POINT_LIMIT,
                                         hi=TRACKING_POINT_LIMIT)),
    )


def load_search_bounds(f: Fields, thrusters):
    """Genome bounds: thruster angle bounds plus the ``search`` block of the vehicle file."""
    f.reject_unknown(_SEARCH_FIELDS)
    parts = {}
    for key, default, top in (("kp", None, GAIN_LIMITS["kp"]), ("kd", None, GAIN_LIMITS["kd"]),
                              ("ki_ratio", DEFAULT_KI_RATIO, 0.99)):
        args = (key, 2) if default is None else (key, 2, list(default))
        lo, hi = f.vector(*args, lo=0.0, hi=top)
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


def check_configuration(config, vehicle, source="configuration"):
    """Raise ConfigError if ``config`` does not fit ``vehicle`` (count, bounds, finiteness)."""
    n = vehicle.thrusters.n
    for key in ("azimuth", "elevation"):
        value = np.asarray(getattr(config, key))
        if value.shape != (n,):
            raise ConfigError(source, key, f"needs {n} values for vehicle {vehicle.name}",
                              list(value.ravel()), True)
    x = config.to_vector()
    if not np.all(np.isfinite(x)):
        raise ConfigError(source, "configuration", "must be finite", list(x), True)
    t = vehicle.thrusters
    for key, value, lo, hi in (("azimuth", config.azimuth, t.az_min, t.az_max),
                               ("elevation", config.elevation, t.el_min, t.el_max)):
        for i, (v, a, c) in enumerate(zip(value, lo, hi, strict=True)):
            if not a - 1e-9 <= v <= c + 1e-9:
                raise ConfigError(source, f"{key}[{i}]", f"outside the bounds of thruster "
                                  f"{t.names[i]} [{a:.4g}, {c:.4g}] rad", float(v), True)
    for key in ("kp", "kd", "ki"):
        value = np.asarray(getattr(config, key))
        if value.shape != (6,) or np.any(value < 0) or np.any(value > GAIN_LIMITS[key]):
            raise ConfigError(source, key, f"needs 6 gains in [0, {GAIN_LIMITS[key]:g}]",
                              list(value.ravel()), True)
    r = np.asarray(config.tracking_point)
    if r.shape != (3,) or np.any(np.abs(r) > TRACKING_POINT_LIMIT):
        raise ConfigError(source, "tracking_point", f"needs 3 coordinates within "
                          f"±{TRACKING_POINT_LIMIT:g} m", list(np.ravel(r)), True)
    return config


_FILE_FIELDS = _CONFIG_FIELDS | {"name", "vehicle", "task", "fitness", "created_by"}


def load_configuration_file(path, vehicle):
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


def configuration_document(config, vehicle, task=None, fitness=None):
    """Mapping to write as a configuration YAML that ``load_configuration_file`` reads."""
    doc = {"name": config.name, "vehicle": vehicle.name}
    if task is not None:
        doc["task"] = task
    doc.update(config.to_dict())
    if fitness is not None:
        doc["fitness"] = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v))
                          for k, v in fitness.items()}
    return doc


def resolve_configuration(vehicle, spec):
    """The configuration ``spec`` names: '' the baseline, a ``.yaml`` path a file, else a name.

    Lets a node start from a configuration that ``auv-reconfig optimize`` wrote.
    """
    if not spec:
        return vehicle.baseline_configuration
    if str(spec).endswith((".yaml", ".yml")):
        return load_configuration_file(spec, vehicle)
    return vehicle.configuration(spec)


def config_to_dict(config):
    """JSON-ready dict of a core configuration, radians and degrees."""
    return {"name": config.name,
            "azimuth": [float(v) for v in config.azimuth],
            "elevation": [float(v) for v in config.elevation],
            "azimuth_deg": [round(math.degrees(v), 3) for v in config.azimuth],
            "elevation_deg": [round(math.degrees(v), 3) for v in config.elevation],
            "kp": [float(v) for v in config.kp], "kd": [float(v) for v in config.kd],
            "ki": [float(v) for v in config.ki],
            "tracking_point": [float(v) for v in config.tracking_point]}


def config_from_dict(d):
    """Inverse of ``config_to_dict``."""
    return PropulsionConfig(name=d["name"], azimuth=np.array(d["azimuth"]),
                            elevation=np.array(d["elevation"]), kp=np.array(d["kp"]),
                            kd=np.array(d["kd"]), ki=np.array(d.get("ki", [0.0] * 6)),
                            tracking_point=np.array(d["tracking_point"]))
