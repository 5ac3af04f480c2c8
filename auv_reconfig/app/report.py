"""``auv-reconfig report <bag>``: per-task metrics and plots of a recorded run.

Reads any rosbag2 MCAP bag carrying the suite's topics (``analysis.rundata``),
prints the per-task table of ``analysis.metrics`` and writes ``report.md``,
``metrics.json`` and the PNGs of ``analysis.plots``. Unusable input (not a bag,
no suite topic, bad vehicle file) is one line and exit status 2.
"""

import json
import math
import sys
from dataclasses import asdict
from pathlib import Path

from auv_reconfig.analysis.metrics import compute, task_segments_quiet
from auv_reconfig.analysis.plots import plot_all
from auv_reconfig.analysis.rundata import ReportError, load_run
from auv_reconfig.app.common import Parser, UsageError
from auv_reconfig.recording import BagError


def _fmt(value, spec):
    return '—' if value is None or (isinstance(value, float) and math.isnan(value)) \
        else format(value, spec)


def format_table(report):
    """The per-task metrics as a Markdown table."""
    head = ('| # | task | start s | duration s | tracking RMS m (status) | tracking RMS m '
            '(odom vs ref) | energy J | saturated % | reconf. latency s | configuration |')
    lines = [head, '|' + '---|' * 10]
    for t in report.tasks:
        lines.append(f'| {t.index} | {t.task} | {_fmt(t.start, ".1f")} | '
                     f'{_fmt(t.duration, ".1f")} | {_fmt(t.tracking_rms_status, ".4f")} | '
                     f'{_fmt(t.tracking_rms_odom, ".4f")} | {_fmt(t.energy, ".1f")} | '
                     f'{_fmt(t.saturated_percent, ".1f")} | '
                     f'{_fmt(t.reconfiguration_latency, ".2f")} | {t.configuration} |')
    return '\n'.join(lines)


def format_report(report):
    """Markdown text of the whole report."""
    parts = [f'# Run report\n\nbag: `{report.bag}`\n', '## Tasks\n', format_table(report), '']
    if report.faults:
        parts += ['## Thruster faults\n', '| t s | thruster | kind | source | message |',
                  '|' + '---|' * 5]
        parts += [f'| {f["time"]:.2f} | {f["thruster"]} | {f["kind"]} | {f["source"]} | '
                  f'{f["message"]} |' for f in report.faults]
        parts.append('')
    if report.reconfigurations:
        parts += ['## Reconfigurations\n',
                  'decision: task_change (what a task flies), look_ahead (a refinement asked '
                  'for while the previous task flew), fault; flies: plan, refined (beat the '
                  'plan on the same plants), contingency (the plan\'s answer to the fault); '
                  'J: the objectives of the plan (or contingency) and of the refinement on '
                  'the same plants.\n',
                  '| t s | task | decision | flies | applied | steps to apply | old -> new | '
                  'new azimuth / elevation deg | plan J -> refined J | latency s | '
                  'generations |', '|' + '---|' * 11]
        for e in report.reconfigurations:
            angles = (' '.join(f'{a:.0f}' for a in e['new_azimuth_deg']) + ' / '
                      + ' '.join(f'{a:.0f}' for a in e['new_elevation_deg']))
            steps = e.get('steps_to_apply', -1)
            parts.append(f'| {e["time"]:.1f} | {e["task"]} | {e.get("trigger", "")} | '
                         f'{e.get("source", "") or "—"} | {e["applied"]} | '
                         f'{steps if steps >= 0 else "—"} | {e["old"]} -> {e["new"]} | '
                         f'{angles} | {_fmt(e.get("baseline_objective"), ".4f")} -> '
                         f'{_fmt(e.get("refined_objective"), ".4f")} | {e["latency"]:.2f} | '
                         f'{e["generations"]} |')
        parts.append('')
    if report.notes:
        parts += ['## Notes\n'] + [f'- {n}' for n in dict.fromkeys(report.notes)] + ['']
    if report.plots:
        parts += ['## Plots\n'] + [f'![{Path(p).stem}]({Path(p).name})' for p in report.plots]
    return '\n'.join(parts) + '\n'


def _json_safe(value):
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def write_report(bag, out, vehicle_file=None, mission_file=None, plots=True, namespace=None):
    """Compute the report of ``bag`` and write report.md, metrics.json and PNGs into ``out``.

    This is the call for a launcher (``make mission``) once the recorder has stopped.
    Returns the :class:`Report`. Raises BagError / ReportError for unusable input.
    """
    run = load_run(bag, vehicle_file, mission_file, namespace)
    report = compute(run)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f'{out}: cannot create the report directory ({exc.strerror})') \
            from None
    if plots:
        report.plots = plot_all(run, report, task_segments_quiet(run), out)
    (out / 'report.md').write_text(format_report(report), encoding='utf-8')
    payload = _json_safe({'bag': report.bag, 'tasks': [asdict(t) for t in report.tasks],
                          'reconfigurations': report.reconfigurations,
                          'faults': report.faults,
                          'notes': list(dict.fromkeys(report.notes)),
                          'plots': report.plots})
    (out / 'metrics.json').write_text(json.dumps(payload, indent=2), encoding='utf-8')
    return report


def default_out(bag):
    """``<bag dir>/../report``: beside the bag in a run directory."""
    bag = Path(bag)
    base = bag.parent if bag.is_file() else bag
    return base.parent / 'report'


def main(argv=None):
    """``auv-reconfig report <bag>``; returns the exit status (2 for unusable input)."""
    parser = Parser(prog='auv-reconfig report',
                    description='print metrics and plot a recorded bag')
    parser.add_argument('bag', help='rosbag2 MCAP bag directory or .mcap file')
    parser.add_argument('--out', '--output', dest='out',
                        help='directory for report.md, metrics.json and the PNGs '
                        '(default: <bag>/../report)')
    parser.add_argument('--vehicle', help='vehicle YAML (default: the one stored in the bag)')
    parser.add_argument('--mission', help='mission YAML (default: the one stored in the bag)')
    parser.add_argument('--namespace', help="the vehicle's namespace when the bag holds several")
    parser.add_argument('--no-plots', action='store_true', help='metrics only')
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    except UsageError as exc:
        print(f'auv-reconfig report: error: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else default_out(args.bag)
    try:
        report = write_report(args.bag, out, args.vehicle, args.mission,
                              plots=not args.no_plots, namespace=args.namespace)
    except (BagError, ReportError) as exc:
        print(f'auv-reconfig report: {exc}', file=sys.stderr)
        return 2
    print(format_table(report))
    for n in dict.fromkeys(report.notes):
        print(f'note: {n}')
    print(f'report written to {out}/report.md ({len(report.plots)} plots)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
