"""PNG plots of a recorded run (matplotlib, Agg): path, tracking error, thrusts, angles, energy.

3-D path against the reference with the mission's turbine drawn, tracking error,
measured and commanded thrusts, thruster angles with their setpoints and the
reconfiguration markers, power and energy, and the GA's convergence per answer.
"""

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from auv_reconfig.analysis.metrics import Report, Segment, odom_vs_reference, power_series
from auv_reconfig.analysis.rundata import RunData, joint_table

if TYPE_CHECKING:  # matplotlib is imported where it is drawn with
    from mpl_toolkits.mplot3d.axes3d import Axes3D

PLOTS = ('path3d', 'tracking_error', 'thrusts', 'angles', 'energy', 'ga_convergence')


def _markers(ax, run):
    if run.has('reconfiguration'):
        for t in run.series['reconfiguration'].t:
            ax.axvline(t, color='tab:red', ls=':', lw=1.0)


def _task_spans(ax, segs):
    for k, seg in enumerate(segs):
        ax.axvspan(seg.start, seg.end, color=f'C{k % 10}', alpha=0.08, lw=0)
        ax.text(seg.start, 1.0, f' {seg.name}', transform=ax.get_xaxis_transform(),
                va='top', fontsize=8)


def _finish(fig, out, name, written):
    path = Path(out) / f'{name}.png'
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    written.append(str(path))


def draw_turbine(ax: "Axes3D", turbine: Mapping[str, Any]) -> None:
    """Rotor disk, nacelle and tower of the mission's turbine on a 3D NED axis."""
    hub = np.asarray(turbine.get('hub', (0, 0, 0)), float)
    radius = float(turbine.get('rotor_radius', 0.0))
    psi = math.radians(float(turbine.get('axis_deg', 0.0)))
    axis = np.array([math.cos(psi), math.sin(psi), 0.0])
    side = np.array([-math.sin(psi), math.cos(psi), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    a = np.linspace(0, 2 * math.pi, 60)
    ring = hub + radius * (np.outer(np.cos(a), side) + np.outer(np.sin(a), up))
    ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color='0.3', lw=1.5, label='turbine rotor')
    for b in range(3):  # three blades
        ang = b * 2 * math.pi / 3
        tip = hub + radius * (math.cos(ang) * side + math.sin(ang) * up)
        ax.plot(*zip(hub, tip, strict=True), color='0.3', lw=2)
    nacelle = np.array([hub - 1.0 * axis, hub + 1.5 * axis])
    ax.plot(nacelle[:, 0], nacelle[:, 1], nacelle[:, 2], color='0.2', lw=5)
    seabed = float(turbine.get('seabed_depth', hub[2] + radius))
    ax.plot([hub[0], hub[0]], [hub[1], hub[1]], [hub[2], seabed], color='0.4', lw=3)


def plot_all(run: RunData, report: Report, segs: list[Segment], out: str | Path) -> list[str]:
    """Write the PNG plots into ``out``; returns their paths; notes what is left out."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    written: list[str] = []
    tracking = odom_vs_reference(run)
    powers = power_series(run)

    # 3D path vs reference, turbine drawn.
    if run.has('odom'):
        fig = plt.figure(figsize=(8, 6))
        ax = fig.add_subplot(projection='3d')
        o = run.series['odom']
        p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                       m.pose.pose.position.z] for m in o.msgs])
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.5, label='vehicle (body origin)')
        if tracking is not None:
            ref = tracking[2]
            ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], '--', lw=1.0, marker='.',
                    markevery=max(1, len(ref) // 20), label='reference (tracking point)')
        turbine = (run.mission or {}).get('turbine') if isinstance(run.mission, dict) else None
        if isinstance(turbine, dict):
            draw_turbine(ax, turbine)
        ax.set_xlabel('north x, m')
        ax.set_ylabel('east y, m')
        ax.set_zlabel('down z, m')
        # Equal metres on every axis: a helix must look like one.
        lims = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
        ax.set_box_aspect(np.maximum(lims[:, 1] - lims[:, 0], 1e-6))
        ax.invert_zaxis()
        ax.legend(loc='upper left', fontsize=8)
        ax.set_title('path (world_ned)')
        _finish(fig, out, 'path3d', written)
    else:
        report.notes.append(f'no {run.topic("odom")}: no path plot')

    # Tracking error.
    if run.has('status') or tracking is not None:
        fig, ax = plt.subplots(figsize=(9, 4))
        if run.has('status'):
            s = run.series['status']
            ax.plot(s.t, [m.tracking_error for m in s.msgs], lw=1.0,
                    label='mission_status.tracking_error')
        if tracking is not None:
            ax.plot(tracking[0], tracking[3], lw=1.0, alpha=0.7, label='odom vs reference')
        _task_spans(ax, segs)
        _markers(ax, run)
        ax.set_xlabel('sim time, s')
        ax.set_ylabel('tracking error, m')
        ax.legend(fontsize=8)
        _finish(fig, out, 'tracking_error', written)
    else:
        report.notes.append('no tracking error to plot')

    # Thrusts (measured and commanded).
    if powers is not None:
        t, names, thrust, _ = powers
        fig, ax = plt.subplots(figsize=(9, 4))
        for k, name in enumerate(names):
            ax.plot(t, thrust[:, k], color=f'C{k}', lw=1.0, label=name)
        if run.has('command'):
            c = run.series['command']
            cnames, cmd = joint_table(c, 'propeller', 'effort')
            for k, name in enumerate(cnames):
                color = f'C{names.index(name)}' if name in names else f'C{k}'
                ax.plot(c.t, cmd[:, k], color=color, ls='--', lw=0.7)
        _task_spans(ax, segs)
        _markers(ax, run)
        ax.set_xlabel('sim time, s')
        ax.set_ylabel('thrust, N (dashed: commanded)')
        ax.legend(fontsize=8, ncol=2)
        _finish(fig, out, 'thrusts', written)
    else:
        report.notes.append('no thrusts to plot')

    # Thruster angles (state and setpoint).
    if run.has('state'):
        s = run.series['state']
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        for ax, joint in zip(axes, ('azimuth', 'elevation'), strict=True):
            names, ang = joint_table(s, joint, 'position')
            for k, name in enumerate(names):
                ax.plot(s.t, np.degrees(ang[:, k]), color=f'C{k}', lw=1.0, label=name)
            if run.has('setpoint'):
                sp = run.series['setpoint']
                snames, sang = joint_table(sp, joint, 'position')
                for k, name in enumerate(snames):
                    color = f'C{names.index(name)}' if name in names else f'C{k}'
                    ax.step(sp.t, np.degrees(sang[:, k]), where='post', color=color, ls='--',
                            lw=0.7)
            _task_spans(ax, segs)
            _markers(ax, run)
            ax.set_ylabel(f'{joint}, deg')
        axes[0].legend(fontsize=8, ncol=2)
        axes[-1].set_xlabel('sim time, s (dashed: setpoint, dotted red: reconfiguration)')
        _finish(fig, out, 'angles', written)

    # Energy.
    if powers is not None and powers[3] is not None:
        t, p = powers[0], powers[3]
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        ax1.plot(t, p, lw=1.0)
        ax1.set_ylabel('thruster power, W')
        cumulative = np.concatenate([[0.0], np.cumsum(np.diff(t) * 0.5 * (p[1:] + p[:-1]))])
        ax2.plot(t, cumulative / 1000.0, lw=1.5)
        ax2.set_ylabel('energy, kJ')
        ax2.set_xlabel('sim time, s')
        for ax in (ax1, ax2):
            _task_spans(ax, segs)
            _markers(ax, run)
        _finish(fig, out, 'energy', written)

    # GA convergence.
    if run.has('progress'):
        s = run.series['progress']
        runs: list[tuple[str, list[tuple[int, float]]]] = []
        for m in s.msgs:
            if not runs or m.task_name != runs[-1][0] or m.generation <= runs[-1][1][-1][0]:
                runs.append((m.task_name, []))
            runs[-1][1].append((m.generation, m.best_objective))
        fig, ax = plt.subplots(figsize=(7, 4))
        for k, (task, pts) in enumerate(runs):
            g, f = zip(*pts, strict=True)
            ax.plot(g, f, marker='.', color=f'C{k % 10}', label=task)
        ax.set_xlabel('generation')
        ax.set_ylabel('best objective (lower is better)')
        ax.set_title('GA convergence per reconfiguration')
        ax.legend(fontsize=8)
        _finish(fig, out, 'ga_convergence', written)
    else:
        report.notes.append(f'no {run.topic("progress")}: no GA convergence plot')
    return written
