"""What every command group of ``quad-ftc`` shares: the one-line error, exit statuses, output.

User errors (a bad file, an unknown case, a bad value) print one line naming the file and
field and exit with status 2; no traceback. A flight that ran exits 0 whatever its outcome
(a crash is a result, not an error); ``--fail-on-loss`` exits 1 when an outcome is a loss.
"""

import argparse
import json

from quad_ftc.core.score.metrics import format_scorecards, lost_control
from quad_ftc.graph.environment import domain_id_argument

EXIT_USER_ERROR = 2
EXIT_LOST_CONTROL = 1   # with --fail-on-loss


class UserError(Exception):
    """An error the user can fix; printed as one line."""


def exit_status(args, cards):
    """0 for flights that ran; EXIT_LOST_CONTROL if asked to fail on a lost flight."""
    return EXIT_LOST_CONTROL if getattr(args, 'fail_on_loss', False) and lost_control(cards) \
        else 0


def print_cards(cards, as_json):
    """Print scorecards: one table (and each runtime parameter change), or strict JSON."""
    if as_json:
        # Strict JSON: the scorecard holds no NaN or Infinity (they are null), checked here.
        print(json.dumps(cards[0] if len(cards) == 1 else cards, indent=2, allow_nan=False))
    else:
        print(format_scorecards(cards))
        from quad_ftc.analysis.provenance import describe_change
        for card in cards:
            for change in card.get('parameter_changes', ()):
                print(f'{card.get("bag", card["controller"])}: runtime parameter change '
                      f'{describe_change(change)}')


def add_fail_on_loss(sub):
    """Add ``--fail-on-loss`` to a command that flies or scores."""
    sub.add_argument('--fail-on-loss', action='store_true',
                     help=f'exit with status {EXIT_LOST_CONTROL} if an outcome is lost_altitude, '
                          'lost_attitude, crashed or diverged (for scripts; default: 0 for '
                          'every flight that ran)')


def add_graph_options(sub):
    """Add the options of a command that flies through the node graph."""
    sub.add_argument('--domain-id', type=domain_id_argument, metavar='0..101',
                     help='ROS_DOMAIN_ID for the graph (default: $ROS_DOMAIN_ID or a free '
                          'pick)')
    sub.add_argument('--timeout', type=float, default=None,
                     help='give up after this many wall seconds')
    sub.add_argument('--composed', action='store_true',
                     help='every node in this one process (like a component container): '
                          'same nodes and topics, about 3x faster')
    sub.add_argument('--free-running', action='store_true',
                     help='no lockstep: the plant runs on a wall timer (live use)')
    sub.add_argument('--real-time-factor', type=float, default=1.0,
                     help='with --free-running: simulated seconds per wall second')


def requested_domain(args):
    """Return (the flight's domain or None for a free pick, what the banner says of it)."""
    import os
    if args.domain_id is not None:
        return args.domain_id, f'ROS_DOMAIN_ID {args.domain_id}'
    text = os.environ.get('ROS_DOMAIN_ID')
    if text is None:
        return None, 'a free ROS_DOMAIN_ID'
    try:
        domain = domain_id_argument(text)
    except argparse.ArgumentTypeError as exc:
        raise UserError(f'ROS_DOMAIN_ID (from the environment): {exc}') from None
    return domain, f'ROS_DOMAIN_ID {domain} from the environment'
