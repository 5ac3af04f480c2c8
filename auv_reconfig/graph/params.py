"""Node parameters as data: one ``Param`` row per parameter, and its rule.

Each node lists its parameters once as ``Param`` rows (name, default,
description, range or check); ``problem`` says why a value breaks its row's rule.
``ros.params.declare`` declares the rows on a node (descriptors, the on-set
check, the post-set apply); the help text, the bring-up and the tests read the
same rows without ROS.
"""

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Param:
    """One parameter: ``lo``/``hi`` bound scalars and every element of an array.

    ``size`` fixes an array's length; ``check`` is an extra rule returning an error
    text or None; ``read_only`` parameters cannot change after start-up.
    """

    name: str
    default: object
    description: str
    lo: float = None
    hi: float = None
    size: int = None
    check: object = None
    read_only: bool = False
    allow_inf: bool = False


def problem(p: Param, value):
    """Why ``value`` is not acceptable for ``p`` (one line), or None."""
    if isinstance(p.default, (list, tuple)) and p.default and isinstance(p.default[0], str):
        pass  # a list of strings: its rule, if any, is the check
    elif isinstance(p.default, (list, tuple)):
        arr = np.asarray(value, dtype=float) if len(value) else np.zeros(0)
        if p.size is not None and arr.size != p.size:
            return f'{p.name}: needs {p.size} numbers, got {list(value)}'
        if not np.all(np.isfinite(arr)):
            return f'{p.name}: must be finite, got {list(value)}'
        if p.lo is not None and np.any(arr < p.lo):
            return f'{p.name}: every element must be >= {p.lo}, got {list(value)}'
        if p.hi is not None and np.any(arr > p.hi):
            return f'{p.name}: every element must be <= {p.hi}, got {list(value)}'
    elif isinstance(p.default, float) and not isinstance(value, bool):
        v = float(value)
        if math.isnan(v) or (math.isinf(v) and not p.allow_inf):
            return f'{p.name}: must be finite, got {value}'
        if p.lo is not None and v < p.lo:
            return f'{p.name}: must be >= {p.lo}, got {value}'
        if p.hi is not None and v > p.hi:
            return f'{p.name}: must be <= {p.hi}, got {value}'
    elif isinstance(p.default, int) and not isinstance(p.default, bool):
        if p.lo is not None and value < p.lo:
            return f'{p.name}: must be >= {p.lo}, got {value}'
        if p.hi is not None and value > p.hi:
            return f'{p.name}: must be <= {p.hi}, got {value}'
    if p.check is not None:
        why = p.check(value)
        if why and not why.startswith(f'{p.name}:'):
            why = f'{p.name}: {why}'
        return why
    return None
