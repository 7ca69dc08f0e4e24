"""The ``quad-ftc`` command line: fly cases offline or through the graph, and analyse bags.

One module per command group: ``flights`` (sim, fly, rerun), ``bags`` (score, compare,
report, replay, bag repair), ``campaigns`` (campaign run, case, fly, report); ``common``
holds what they share. Each command parses its options, calls the library and prints.

User errors (a bad file, an unknown case, a bad value) print one line naming the file and
field and exit with status 2; no traceback. A flight that ran exits 0 whatever its outcome
(a crash is a result, not an error); ``--fail-on-loss`` exits 1 when an outcome is a loss.
"""

import argparse
import sys

from quad_ftc import __version__
from quad_ftc.cli import bags, campaigns, flights, reference
from quad_ftc.cli.common import EXIT_LOST_CONTROL, EXIT_USER_ERROR, UserError
from quad_ftc.core.config.parse import ConfigError

__all__ = ['build_parser', 'EXIT_LOST_CONTROL', 'EXIT_USER_ERROR', 'main', 'UserError']

# The sub-commands, in the order ``quad-ftc --help`` lists them.
COMMANDS = (flights.add_sim, flights.add_fly, flights.add_rerun, bags.add_score,
            bags.add_compare, bags.add_report, bags.add_replay, campaigns.add_campaign,
            bags.add_bag, reference.add_reference)


def build_parser():
    """Build the argument parser (sub-commands)."""
    parser = argparse.ArgumentParser(
        prog='quad-ftc', description='Fault-tolerant quadrotor control (Nguyen & Hong 2019).')
    parser.add_argument('--version', action='version', version=f'quad_ftc {__version__}')
    commands = parser.add_subparsers(dest='command', required=True)
    for add in COMMANDS:
        add(commands)
    return parser


def main(argv=None):
    """Entry point of ``quad-ftc``."""
    try:
        try:
            args = build_parser().parse_args(argv)
            status = args.run(args)
        except (ConfigError, UserError) as exc:
            print(f'quad-ftc: error: {exc}', file=sys.stderr)
            status = EXIT_USER_ERROR
        except SystemExit as exc:   # argparse: --help, --version, a usage error
            status = exc.code
        # Flushed here, not at exit: a pipe's reader that left shows up now, and is caught.
        sys.stdout.flush()
        return status
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # `quad-ftc score A B | head -1`, any command: the reader left. What is still buffered
        # would fail again when Python flushes at exit, so stdout points at nothing first.
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return 0
