"""The ``quad-ftc`` command line: run cases offline (and, later, fly, score, report).

User errors (a bad file, an unknown case, a bad value) print one line naming the file and
field and exit with status 2; no traceback.
"""

import argparse
import json
import sys

from quad_ftc import __version__
from quad_ftc.core.config import ConfigError
from quad_ftc.core.metrics import format_scorecards, scorecard
from quad_ftc.core.runner import run_case
from quad_ftc.core.scenario import load_case, load_controller, load_flight
from quad_ftc.core.vehicle import load_vehicle

EXIT_USER_ERROR = 2


class UserError(Exception):
    """An error the user can fix; printed as one line."""


def _simulate(args):
    vehicle = load_vehicle(args.vehicle)
    flight = load_flight(args.flight)
    case = load_case(args.case)
    controllers = [load_controller(c) for c in args.controller or ['masmc']]
    cards = []
    for controller in controllers:
        log, wall_s = run_case(case, controller, flight, vehicle)
        cards.append(scorecard(log, vehicle, case.name, controller.law, wall_s,
                               has_network=controller.law == 'masmc'))
    if args.json:
        print(json.dumps(cards[0] if len(cards) == 1 else cards, indent=2))
    else:
        print(format_scorecards(cards))
    return 0 if all(c['finite'] for c in cards) else 1


def build_parser():
    """Build the argument parser (sub-commands)."""
    parser = argparse.ArgumentParser(
        prog='quad-ftc', description='Fault-tolerant quadrotor control (Nguyen & Hong 2019).')
    parser.add_argument('--version', action='version', version=f'quad_ftc {__version__}')
    commands = parser.add_subparsers(dest='command', required=True)

    sim = commands.add_parser('sim', help='fly a case offline and print its scorecard')
    sim.add_argument('--case', required=True,
                     help='a name under config/cases/ (case1..case4) or a YAML path')
    sim.add_argument('--controller', action='append',
                     help='nasmc, masmc or a parameter file; repeat to compare side by side '
                          '(default: masmc)')
    sim.add_argument('--flight', help='loop rates and position gains (default: '
                                      'config/flight.yaml)')
    sim.add_argument('--vehicle', help='vehicle parameters (default: config/vehicle.yaml)')
    sim.add_argument('--json', action='store_true',
                     help='print the scorecard as JSON (a list if several controllers)')
    sim.set_defaults(run=_simulate)
    return parser


def main(argv=None):
    """Entry point of ``quad-ftc``."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ConfigError, UserError) as exc:
        print(f'quad-ftc: error: {exc}', file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
