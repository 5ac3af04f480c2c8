"""``auv-reconfig``: the suite's command line (offline optimisation, simulation, reports).

Each subcommand lives in its own module with a ``main(argv) -> int``; errors a
user can cause print one line and exit with status 2, never a traceback.
"""

import importlib
import os
import sys

COMMANDS = {
    "optimize": ("auv_reconfig.app.optimize", "find the best configuration for one task of a "
                 "mission"),
    "simulate": ("auv_reconfig.app.simulate", "run a whole mission in-process, fixed or "
                 "reconfigured"),
    "results": ("auv_reconfig.app.results", "write results/reconfiguration.md and the "
                "convergence plot"),
    "mission": ("auv_reconfig.app.mission", "run the mission across the separate node "
                "processes, recorded"),
    "report": ("auv_reconfig.app.report", "print metrics and plot a recorded bag"),
    "bag": ("auv_reconfig.app.bag", "repair a bag cut short by a crash, or list one"),
    "faults": ("auv_reconfig.app.faults", "write results/fault_recovery.md: a thruster dies "
               "mid-survey"),
    "plan": ("auv_reconfig.app.plan", "compute the mission plan (every task's configuration "
             "and contingencies) before departure"),
    "study": ("auv_reconfig.app.study", "run a design study's points on Dask (a local "
              "cluster or --scheduler)"),
}


def _usage():
    lines = ["usage: auv-reconfig <command> [options]", "", "commands:"]
    lines += [f"  {name:<10} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "auv-reconfig <command> --help for the options of one command"]
    return "\n".join(lines)


def main(argv=None):
    """Dispatch to a subcommand; return the process exit status."""
    try:
        return _dispatch(argv)
    except BrokenPipeError:
        # Output piped into a reader that stopped (| head): quiet, as Unix tools are.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


def _dispatch(argv):
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"auv-reconfig: unknown command {name!r} (commands: {', '.join(COMMANDS)})",
              file=sys.stderr)
        return 2
    module, _ = COMMANDS[name]
    return importlib.import_module(module).main(rest)


if __name__ == "__main__":
    sys.exit(main())
