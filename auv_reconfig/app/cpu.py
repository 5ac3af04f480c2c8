"""CPU time of the node processes over the control loop, as ms of CPU per control step.

The bring-up samples every node process's CPU time (user + system, all its
threads, from the OS through psutil) each time it polls its children (every
0.1 s). The simulator's loop statistics give the loop's wall-clock window
(``time.monotonic``, one clock for every process of the machine) and the steps
taken in it; ``CpuMeter.per_step`` interpolates each process's CPU time at the
window's two ends, so start-up and shutdown are left out, and divides by the
steps. A node that was restarted counts each of its processes over the part
of the window it lived. ``LOOP_NODES`` (everything but the optimizer, whose
search is not the loop's cost) make the total.
"""

import bisect

import psutil

LOOP_NODES = ('simulator', 'controller', 'allocator', 'supervisor', 'recorder', 'loop')


class CpuMeter:
    """CPU-time samples of named processes; their CPU per control step over a window."""

    def __init__(self):
        self._procs = {}  # pid -> (name, psutil.Process)
        self._samples = {}  # pid -> ([monotonic s], [CPU s])

    def sample(self, children, now):
        """Read the CPU time of each ``(name, pid)`` in ``children`` at monotonic ``now``."""
        for name, pid in children:
            if pid not in self._procs:
                try:
                    self._procs[pid] = (name, psutil.Process(pid))
                except psutil.Error:
                    continue
                self._samples[pid] = ([], [])
            try:
                t = self._procs[pid][1].cpu_times()
            except psutil.Error:
                continue  # it ended: its last sample stands
            times, cpu = self._samples[pid]
            times.append(now)
            cpu.append(t.user + t.system)

    def per_step(self, start, end, steps):
        """{node: CPU ms per step} over [start, end] monotonic s, plus ``loop_total``.

        Empty when there is no window or no step.
        """
        if not steps or end is None or start is None or end <= start:
            return {}
        used = {}
        for pid, (times, cpu) in self._samples.items():
            if len(times) < 2 or times[-1] <= start or times[0] >= end:
                continue
            a, b = max(start, times[0]), min(end, times[-1])
            name = self._procs[pid][0]
            used[name] = used.get(name, 0.0) + _at(times, cpu, b) - _at(times, cpu, a)
        out = {name: 1e3 * s / steps for name, s in sorted(used.items())}
        out['loop_total'] = sum(v for k, v in out.items() if k in LOOP_NODES)
        return out


def _at(times, values, t):
    """``values`` linearly interpolated at ``t`` (inside ``times``)."""
    i = bisect.bisect_left(times, t)
    if i == 0:
        return values[0]
    if i >= len(times):
        return values[-1]
    t0, t1 = times[i - 1], times[i]
    w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
    return values[i - 1] + w * (values[i] - values[i - 1])
