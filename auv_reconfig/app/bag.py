"""``auv-reconfig bag``: look after recorded bags.

``auv-reconfig bag repair <bag>`` rewrites a bag whose recorder was killed
(no summary, no footer: independent readers refuse it) into a complete one,
losing at most its last unfinished chunk; the damaged file is kept beside it.
``--output DIR`` writes the complete bag into the new directory DIR instead (when
the bag's disk is full) and leaves the bag as it is. A bag with no complete chunk
(header only) is refused, and so is a repair that cannot be written: one line,
status 2, nothing changed.
``auv-reconfig bag info <bag>`` prints its topics, counts and whether it is
complete.
"""

import sys

from auv_reconfig.app.common import Parser, UsageError
from auv_reconfig.recording import BagError, BagReader, repair


def _repair(args):
    result = repair(args.bag, output=args.output)
    if result['output'] is not None:
        print(f'{args.bag}: repaired into {result["output"]}, {result["messages"]} messages on '
              f'{result["topics"]} topics kept; {args.bag} is unchanged')
    elif result['damaged'] is None:
        print(f'{args.bag}: complete already ({result["messages"]} messages on '
              f'{result["topics"]} topics); nothing to do')
    else:
        print(f'{args.bag}: repaired, {result["messages"]} messages on {result["topics"]} '
              f'topics kept; the damaged file is {result["damaged"]}')
    return 0


def _info(args):
    bag = BagReader(args.bag)
    state = 'cut short (recorder killed?): run auv-reconfig bag repair' if bag.recovered \
        else 'complete'
    print(f'{bag.mcap_path}: {bag.message_count} messages, {state}')
    for name, t in sorted(bag.topics.items()):
        print(f'  {name:<40} {t.type:<55} {t.count:>8}')
    return 0


def main(argv=None):
    """Entry point of ``auv-reconfig bag``; one line and status 2 for unusable input."""
    p = Parser(prog='auv-reconfig bag', description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest='command', required=True)
    for name, help_ in (('repair', 'rewrite a cut-short bag into a complete one'),
                        ('info', 'topics, counts, completeness')):
        s = sub.add_parser(name, help=help_)
        s.add_argument('bag', help='bag directory or .mcap file')
        if name == 'repair':
            s.add_argument('--output', metavar='DIR', default=None,
                           help='write the repaired bag into the new directory DIR (e.g. on '
                           'another disk) and leave the bag as it is')
    try:
        args = p.parse_args(sys.argv[1:] if argv is None else list(argv))
        return {'repair': _repair, 'info': _info}[args.command](args)
    except (UsageError, BagError) as exc:
        print(f'auv-reconfig bag: error: {exc}', file=sys.stderr)
        return 2
