"""``quad-ftc score``, ``compare``, ``report``, ``replay`` and ``bag repair``: recorded flights."""

import json
from pathlib import Path

from quad_ftc.cli.common import add_fail_on_loss, exit_status, print_cards, UserError
from quad_ftc.core.score.metrics import format_comparison
from quad_ftc.graph.replay import add_replay_arguments


def _bag_card(path):
    """Score one bag from its topics (with the vehicle its provenance names)."""
    from quad_ftc.analysis.bag_log import score_bag
    from quad_ftc.bag import BagError
    try:
        return score_bag(path)[2]
    except BagError as exc:
        raise UserError(str(exc)) from None


def _score(args):
    from quad_ftc.analysis.progress import Progress
    cards = []
    with Progress(len(args.bags), 'scoring') as bar:
        for path in args.bags:
            cards.append(_bag_card(path))
            bar.advance()
    print_cards(cards, args.json)
    return exit_status(args, cards)


def _compare(args):
    cards = [_bag_card(args.bag_a), _bag_card(args.bag_b)]
    if args.json:
        print(json.dumps({'a': cards[0], 'b': cards[1], 'b_minus_a': {
            k: cards[1][k] - cards[0][k] for k in cards[0]
            if isinstance(cards[0][k], float) and isinstance(cards[1].get(k), float)}},
            indent=2, allow_nan=False))
    else:
        print(format_comparison(*cards))
    return 0


def write_report(bags, out_dir):
    """Write the report of ``bags`` into ``out_dir`` (default beside the first bag).

    Returns (page, figure count).
    """
    from quad_ftc.analysis.report import default_report_dir, write_report as write
    from quad_ftc.bag import BagError
    out = Path(out_dir) if out_dir else default_report_dir(bags[0])
    if out.exists() and not out.is_dir():
        raise UserError(f'{out} exists and is not a directory (the report needs one)')
    try:
        page, figures, _ = write(bags, out)
    except BagError as exc:
        raise UserError(str(exc)) from None
    return page, sum(len(f) for f in figures.values())


def _report(args):
    page, count = write_report(args.bags, args.out)
    print(f'report: {page} ({count} figures in {page.parent}/, scorecards.json, '
          'scorecards.txt)')
    return 0


def _replay(args):
    from quad_ftc.bag import BagError
    from quad_ftc.nodes.bag_replay import run_replay
    try:
        return run_replay(args)
    except BagError as exc:
        raise UserError(str(exc)) from None


def _bag_repair(args):
    from quad_ftc.bag import BagError, repair_bag
    try:
        recovered = repair_bag(args.bag, args.out)
    except BagError as exc:
        raise UserError(str(exc)) from None
    print(f'{args.out or args.bag}: recovered {recovered} messages into a valid bag')
    return 0


# -- the commands ------------------------------------------------------------------------

def add_score(commands):
    score = commands.add_parser('score', help='score recorded flights from their topics alone')
    score.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    score.add_argument('--json', action='store_true',
                       help='print the scorecard(s) as JSON (a list if several bags)')
    add_fail_on_loss(score)
    score.set_defaults(run=_score)


def add_compare(commands):
    compare = commands.add_parser('compare', help="two bags' scorecards side by side, "
                                                  'with differences')
    compare.add_argument('bag_a', metavar='BAG_A')
    compare.add_argument('bag_b', metavar='BAG_B')
    compare.add_argument('--json', action='store_true')
    compare.set_defaults(run=_compare)


def add_report(commands):
    report = commands.add_parser('report', help="the paper's figures and one self-contained "
                                                'HTML page from bags (same-case bags '
                                                'overlaid)')
    report.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    report.add_argument('--out', help='directory for the PNGs and report.html (default: '
                                      'FIRST_BAG.report next to the first bag)')
    report.set_defaults(run=_report)


def add_replay(commands):
    replay = commands.add_parser('replay', help='republish a bag with its recorded QoS and '
                                                '/clock from bag time (for use_sim_time '
                                                'nodes, RViz, PlotJuggler)')
    add_replay_arguments(replay)
    replay.set_defaults(run=_replay)


def add_bag(commands):
    bag = commands.add_parser('bag', help='bag tools')
    bag_commands = bag.add_subparsers(dest='bag_command', required=True)
    repair = bag_commands.add_parser('repair', help='rewrite a truncated bag into a valid one '
                                                    'with every complete chunk')
    repair.add_argument('bag', metavar='BAG')
    repair.add_argument('--out', help='write the repaired bag here (default: in place)')
    repair.set_defaults(run=_bag_repair)
