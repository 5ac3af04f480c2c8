"""A short animation of a recorded mission: the vehicle along its path, its thrusters turning.

Two 3-D panels (matplotlib, Agg) per frame, in ``world_ned`` with down drawn
down: the mission (the turbine, every task's reference, the path flown so far
and the vehicle) and a close-up that follows the vehicle (its hull, each
thruster's arrow along its thrust, length proportional to the thrust, coloured
by health, drawn relative to the vehicle), with the task, its state and the
sim time in the title. The geometry is ``core.scene``'s, the same the markers of
the live view are built from. Written as a GIF (pillow) of a fixed number of
frames, so its cost does not grow with the mission's length; ``still`` also
writes one frame as a PNG.
"""

import math
from pathlib import Path

import numpy as np

from auv_reconfig.analysis.rundata import RunData, joint_table
from auv_reconfig.core.math3d import Rzyx
from auv_reconfig.core.scene import (
    HEALTH_COLORS,
    HULL_COLOR,
    TRAIL_COLOR,
    hull_semi_axes,
    thrust_arrows,
)

FRAMES = 120  # frames of the whole mission, whatever its length
FPS = 10
CLOSE_UP = 1.2  # m: half the side of the close-up's box
ARROWS_M_PER_N = 0.05  # m per N in the close-up: its thrusts are a few N, its box 2.4 m
_KINDS = {'dead': 'dead', 'stuck': 'stuck', 'stuck_at': 'stuck'}


def _euler(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return phi, theta, psi


def _sample(t, times):
    """Index of the last sample at or before each of ``times`` (0 before the first)."""
    return np.clip(np.searchsorted(t, times, side='right') - 1, 0, max(len(t) - 1, 0))


def _health_track(run, names):
    """[(t, thruster index, state)] of the injected and cleared faults, in time order."""
    out = []
    if not run.has('faults'):
        return out
    s = run.series['faults']
    for t, m in zip(s.t, s.msgs, strict=True):
        if m.thruster not in names or m.source == 'detected':
            continue
        i = names.index(m.thruster)
        if m.source == 'cleared' or m.kind == 'clear':
            state = 'ok'
        elif m.kind == 'efficiency':
            state = 'dead' if m.efficiency <= 0.0 else 'weak'
        else:
            state = _KINDS.get(m.kind, 'ok')
        out.append((float(t), i, state))
    return out


class MissionFrames:
    """The per-frame data of a run: pose, angles, thrusts, health, task label."""

    def __init__(self, run: RunData, frames: int = FRAMES):
        if not run.has('odom') or not run.has('state') or run.vehicle is None:
            raise ValueError('animation: needs odom, thruster_state and the vehicle file')
        o = run.series['odom']
        self.t_odom = o.t
        self.p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                            m.pose.pose.position.z] for m in o.msgs])
        self.att = np.array([_euler(m.pose.pose.orientation) for m in o.msgs])
        s = run.series['state']
        self.names = list(run.vehicle.thrusters.names)
        order = []
        tables = {}
        for joint, attr in (('azimuth', 'position'), ('elevation', 'position'),
                            ('propeller', 'effort')):
            names, values = joint_table(s, joint, attr)
            order = [names.index(n) for n in self.names]
            tables[joint] = values[:, order]
        self.t_state = s.t
        self.az, self.el, self.thrust = tables['azimuth'], tables['elevation'], \
            tables['propeller']
        self.status = run.series['status'] if run.has('status') else None
        self.health = _health_track(run, self.names)
        self.reconfig_t = run.series['reconfiguration'].t if run.has('reconfiguration') \
            else np.zeros(0)
        t0, t1 = float(self.t_odom[0]), float(self.t_odom[-1])
        self.times = np.linspace(t0, t1, max(2, int(frames)))

    def states(self, t: float) -> list[str]:
        """Health state per thruster at sim time ``t``."""
        out = ['ok'] * len(self.names)
        for tf, i, state in self.health:
            if tf <= t:
                out[i] = state
        return out

    def label(self, t: float) -> str:
        """Title line: task, its state and time, and the mission time."""
        if self.status is None:
            return f't = {t:6.1f} s'
        m = self.status.msgs[_sample(self.status.t, [t])[0]]
        task = f'{m.task_name} ({m.task_index + 1}/{m.task_count})' if m.task_name else ''
        return (f'{task} {m.state}  task {m.task_time:5.1f} s  |  mission t = {t:6.1f} s  '
                f'|  {m.configuration}')


def _ellipse_lines(a, b, c, n=40):
    u = np.linspace(0.0, 2.0 * math.pi, n)
    cu, su = np.cos(u), np.sin(u)
    zero = np.zeros(n)
    return [np.column_stack([a * cu, b * su, zero]), np.column_stack([a * cu, zero, c * su]),
            np.column_stack([zero, b * cu, c * su])]


def render(run: RunData, out: str | Path, frames: int = FRAMES, still: str | Path | None = None,
           dpi: int = 72, k: float = ARROWS_M_PER_N) -> Path:
    """Write the animation of ``run`` (``analysis.rundata.RunData``) as a GIF; its path.

    ``still``: a PNG path for one frame (the middle of the run's second task, or of
    the run), or None; ``k`` m of arrow per N of thrust. ValueError when the run
    lacks odometry, thruster states or the vehicle file.

    Every frame has the same axes (the close-up is drawn relative to the vehicle),
    so the figure is drawn whole once and each frame only redraws what moves on
    that background (blitting): about 20 times cheaper than a full draw of two
    3-D axes, which is what keeps a mission's animation well within a minute.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from PIL import Image

    from auv_reconfig.analysis.plots import draw_turbine

    data = MissionFrames(run, frames)
    vehicle = run.vehicle
    assert vehicle is not None  # MissionFrames refuses a run without it
    fig = plt.figure(figsize=(10.0, 5.0), dpi=dpi)
    ax_m = fig.add_subplot(1, 2, 1, projection='3d')
    ax_v = fig.add_subplot(1, 2, 2, projection='3d')
    turbine = (run.mission or {}).get('turbine') if isinstance(run.mission, dict) else None
    if isinstance(turbine, dict) and turbine:
        draw_turbine(ax_m, turbine)
    if run.has('reference'):
        r = run.series['reference']
        ref = np.array([[m.points[0].transforms[0].translation.x,
                         m.points[0].transforms[0].translation.y,
                         m.points[0].transforms[0].translation.z] for m in r.msgs[::5]])
        ax_m.plot(ref[:, 0], ref[:, 1], ref[:, 2], '--', color='0.55', lw=0.8,
                  label='reference')
    moving = []

    def animated(artist):
        artist.set_animated(True)
        moving.append(artist)
        return artist

    flown = animated(ax_m.plot([], [], [], color=TRAIL_COLOR, lw=1.5, label='flown')[0])
    here = animated(ax_m.plot([], [], [], 'o', color=HULL_COLOR[:3], ms=6,
                              label='vehicle')[0])
    lo = data.p.min(axis=0) - 1.0
    hi = data.p.max(axis=0) + 1.0
    if isinstance(turbine, dict) and 'hub' in turbine:
        hub, rr = np.asarray(turbine['hub'], float), float(turbine.get('rotor_radius', 0))
        lo, hi = np.minimum(lo, hub - rr), np.maximum(hi, hub + rr)
    ax_m.set_xlim(lo[0], hi[0])
    ax_m.set_ylim(lo[1], hi[1])
    ax_m.set_zlim(hi[2], lo[2])  # down drawn down
    ax_m.set_box_aspect(np.maximum(hi - lo, 1e-6))
    ax_m.set_xlabel('north, m')
    ax_m.set_ylabel('east, m')
    ax_m.set_zlabel('down, m')
    ax_m.legend(loc='upper left', fontsize=7)
    ax_m.set_title('mission (world_ned)', fontsize=9)

    a, b, c = hull_semi_axes(vehicle)
    hull_body = _ellipse_lines(a, b, c)
    hull = [animated(ax_v.plot([], [], [], color=HULL_COLOR[:3], lw=1.2)[0])
            for _ in hull_body]
    n = len(data.names)
    trail_v = animated(ax_v.plot([], [], [], color=TRAIL_COLOR, lw=1.0)[0])
    arrows = [animated(ax_v.plot([], [], [], lw=3.0)[0]) for _ in range(n)]
    balls = [animated(ax_v.plot([], [], [], 'o', ms=6)[0]) for _ in range(n)]
    labels = [animated(ax_v.text(0, 0, 0, name, fontsize=6)) for name in data.names]
    for setter in (ax_v.set_xlim, ax_v.set_ylim):
        setter(-CLOSE_UP, CLOSE_UP)
    ax_v.set_zlim(CLOSE_UP, -CLOSE_UP)
    ax_v.set_box_aspect((1, 1, 1))
    ax_v.set_xlabel('north, m')
    ax_v.set_ylabel('east, m')
    ax_v.set_zlabel('down, m')
    ax_v.set_title(f'vehicle (relative to it): thrust arrows {k:g} m/N\n'
                   'green ok, orange weak, yellow stuck, red dead', fontsize=8)
    title = animated(fig.suptitle('', fontsize=10, family='monospace'))
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.88, wspace=0.02)

    def draw(j):
        t = float(data.times[j])
        i = _sample(data.t_odom, [t])[0]
        q = _sample(data.t_state, [t])[0]
        p = data.p[i]
        eta = np.concatenate([p, data.att[i]])
        R = Rzyx(*data.att[i])  # noqa: N806
        flown.set_data_3d(data.p[:i + 1, 0], data.p[:i + 1, 1], data.p[:i + 1, 2])
        here.set_data_3d([p[0]], [p[1]], [p[2]])
        for line, pts in zip(hull, hull_body, strict=True):
            w = pts @ R.T
            line.set_data_3d(w[:, 0], w[:, 1], w[:, 2])
        start, end = thrust_arrows(vehicle, eta, data.az[q], data.el[q],
                                   np.nan_to_num(data.thrust[q]), k)
        start, end = start - p, end - p
        states = data.states(t)
        for m in range(n):
            color = HEALTH_COLORS[states[m]][:3]
            arrows[m].set_data_3d([start[m, 0], end[m, 0]], [start[m, 1], end[m, 1]],
                                  [start[m, 2], end[m, 2]])
            arrows[m].set_color(color)
            balls[m].set_data_3d([start[m, 0]], [start[m, 1]], [start[m, 2]])
            balls[m].set_color(color)
            labels[m].set_position_3d(start[m] - R[:, 2] * 0.15)
        recent = data.p[max(0, i - 400):i + 1] - p
        trail_v.set_data_3d(recent[:, 0], recent[:, 1], recent[:, 2])
        title.set_text(data.label(t))

    canvas = fig.canvas
    canvas.draw()  # everything that does not move, once
    # The Agg canvas (matplotlib.use('Agg') above); the stubs know only FigureCanvasBase.
    background = canvas.copy_from_bbox(fig.bbox)  # type: ignore[attr-defined]

    def frame(j):
        draw(j)
        canvas.restore_region(background)
        for artist in moving:
            artist.axes.draw_artist(artist) if artist.axes else fig.draw_artist(artist)
        canvas.blit(fig.bbox)
        return Image.fromarray(np.asarray(canvas.buffer_rgba())).convert('RGB')

    out = Path(out).with_suffix('.gif')
    out.parent.mkdir(parents=True, exist_ok=True)
    if still is not None:
        frame(_still_frame(data)).save(still)
    images = [frame(j).quantize(colors=64, method=Image.Quantize.FASTOCTREE)
              for j in range(len(data.times))]
    images[0].save(out, save_all=True, append_images=images[1:], duration=1000 // FPS,
                   loop=0, optimize=False)
    plt.close(fig)
    return out


def _still_frame(data):
    """The frame for a still: the middle of the second task flown, else of the run."""
    if data.status is not None:
        spans = {}
        for t, m in zip(data.status.t, data.status.msgs, strict=True):
            if m.state == 'running':
                spans.setdefault(m.task_index, [t, t])[1] = t
        if spans:
            key = sorted(spans)[1] if len(spans) > 1 else sorted(spans)[0]
            mid = 0.5 * (spans[key][0] + spans[key][1])
            return int(_sample(data.times, [mid])[0])
    return len(data.times) // 2
