"""What every ``auv-reconfig`` command shares: one-line errors, budget options, tables.

A command is ``main(argv) -> int``; ``run_command`` turns anything a user can
cause (a bad option, an unreadable or invalid file) into one line on stderr and
exit status 2, and Ctrl-C into status 130, never a traceback.
"""

import argparse
import math
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from auv_reconfig.core import defaults
from auv_reconfig.core.schema import ConfigError
from auv_reconfig.core.settings import BUDGET_LIMITS, OptimizerSettings

REPO = Path(__file__).resolve().parents[2]
DEFAULT_MISSION = defaults.MISSION


class UsageError(Exception):
    """A bad command line or input file; printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``UsageError``), not a usage block."""

    def error(self, message):
        """Raise instead of printing the usage and exiting."""
        raise UsageError(message)


def bounded(kind, lo, hi):
    """An argparse type: ``kind`` (int or float) within [lo, hi], finite.

    An integer may be written as people write it: ``1e3`` and ``64.0`` are 1000 and 64.
    """
    what = "an integer" if kind is int else "a number"

    def parse(text):
        try:
            value = float(text)
            if kind is int:
                value = int(text) if text.strip().lstrip("+-").isdigit() else _integral(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
        if not (lo <= value <= hi) or not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {text}")
        return value
    return parse


def _integral(value):
    if not (math.isfinite(value) and value.is_integer()):
        raise ValueError(value)
    return int(value)


def budget_type(name):
    """The argparse type of budget field ``name``, from the one table of limits."""
    kind, lo, hi = BUDGET_LIMITS[name]
    return bounded(kind, lo, hi)


class _Exit(Exception):
    pass


@contextmanager
def _user_errors(prog):
    try:
        yield
    except (ConfigError, UsageError, ValueError) as exc:
        raise _Exit(f"{prog}: error: {exc}") from None
    except KeyError as exc:
        raise _Exit(f"{prog}: error: {exc.args[0]}") from None
    except OSError as exc:
        raise _Exit(f"{prog}: error: {exc.filename or ''}: {exc.strerror or exc}") from None


def run_command(prog, body, argv):
    """Run ``body(argv)``; one line and status 2 for a user's error, 130 on Ctrl-C."""
    try:
        with _user_errors(prog):
            return body(argv)
    except _Exit as exc:
        print(str(exc).splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def deg(values):
    """Angles (rad) as a bracketed list of degrees."""
    return "[" + ", ".join(f"{v:6.1f}" for v in np.degrees(values)) + "]"


def table(headers, rows):
    """A plain-text table with aligned columns."""
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(headers)]
    line = "  ".join(f"{h:<{w}}" for h, w in zip(headers, widths, strict=True))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(f"{str(c):<{w}}" for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(out)


def add_budget(p):
    """The GA budget options shared by ``optimize``, ``simulate`` and ``results``."""
    p.add_argument("--population", type=budget_type("population"), help="GA population")
    p.add_argument("--generations", type=budget_type("generations"), help="GA generations")
    p.add_argument("--deadline", type=budget_type("deadline"),
                   help="wall-clock budget in s (0 = none)")
    p.add_argument("--seed", type=budget_type("seed"), help="random seed")
    p.add_argument("--algorithm", choices=("ga", "nsga2"), default="ga")


def settings_from_args(args, mission, **extra):
    """OptimizerSettings from the budget options, the mission's budget filling the gaps."""
    b = mission.budget
    return OptimizerSettings(
        population=args.population if args.population is not None else b.population,
        generations=args.generations if args.generations is not None else b.generations,
        deadline=args.deadline if args.deadline is not None else 0.0,
        seed=args.seed if args.seed is not None else b.seed,
        algorithm=args.algorithm, **extra)


class Progress:
    """A tqdm bar over generations on stderr (a callable ``optimize`` reports to)."""

    def __init__(self, total, label, enabled=True):
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc=label, unit="gen", file=sys.stderr,
                        disable=not enabled, leave=False)

    def __call__(self, generation, generations, evaluations, best):
        """Advance the bar to ``generation`` and show the best objective and RMS."""
        self.bar.update(generation - self.bar.n)
        self.bar.set_postfix(J=f"{best.objective:.3g}", rms=f"{best.rms:.3f}m")

    def close(self):
        """Remove the bar."""
        self.bar.close()
