"""The ``auv-reconfig`` commands: optimize, simulate, results, mission, report, bag, study.

Each command is a module with ``main(argv) -> int``; ``cli`` dispatches to them.
They drive ``core`` (numerics), ``analysis`` (runs as data) and, for ``mission``,
the node processes.
"""
