"""The ``quad-ftc`` command line: fly cases offline or through the graph, and analyse bags.

Offline (sim) and through the node graph (fly); score, compare, report, replay and rerun
recorded flights.

User errors (a bad file, an unknown case, a bad value) print one line naming the file and
field and exit with status 2; no traceback. A flight that ran exits 0 whatever its outcome
(a crash is a result, not an error); ``--fail-on-loss`` exits 1 when an outcome is a loss.
"""

import argparse
import json
from pathlib import Path
import sys

from quad_ftc import __version__
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import (format_comparison, format_scorecards, lost_control,
                                         scorecard)
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import check_run_length, load_case, load_controller, load_flight
from quad_ftc.graph.environment import domain_id_argument
from quad_ftc.graph.replay import add_replay_arguments
from quad_ftc.recording import add_recording_arguments

EXIT_USER_ERROR = 2
EXIT_LOST_CONTROL = 1   # with --fail-on-loss


class UserError(Exception):
    """An error the user can fix; printed as one line."""


def _simulate(args):
    case, controllers, flight, vehicle = _resolve(args)
    cards = []
    for controller in controllers:
        log, wall_s = run_case(case, controller, flight, vehicle)
        cards.append(scorecard(log, vehicle, case.name, controller.law, wall_s,
                               has_network=controller.uses_network))
    _print_cards(cards, args.json)
    return _exit_status(args, cards)


def _exit_status(args, cards):
    """0 for flights that ran; EXIT_LOST_CONTROL if asked to fail on a lost flight."""
    return EXIT_LOST_CONTROL if getattr(args, 'fail_on_loss', False) and lost_control(cards) \
        else 0


def _resolve(args):
    """Validate the files before anything starts; return (case, controller, flight, vehicle)."""
    vehicle = load_vehicle(args.vehicle)
    flight = load_flight(args.flight)
    case = load_case(args.case)
    check_run_length(case, flight)
    controllers = [load_controller(c) for c in args.controller or ['masmc']]
    return case, controllers, flight, vehicle


def _print_cards(cards, as_json):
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


def _fly_one(args, case_file, controller_file, flight_file, vehicle_file, out, label,
             extra=None, commands=None):
    """Fly one plan through the graph, validate and score its bag.

    ``extra``: more ``--ros-args`` per node (FlightPlan.extra); ``commands``: programs run
    in nodes' places (FlightPlan.commands).
    """
    from quad_ftc.analysis.bag_log import read_flight
    from quad_ftc.bag import BagError, validate_bag
    from quad_ftc.launcher import FlightError, FlightPlan
    from quad_ftc.recording import RecordingFailed
    if out.exists():
        raise UserError(f'{out} exists; a bag is never overwritten (choose another --out)')
    from quad_ftc.nodes.plant_sim import FIELDS as PLANT_FIELDS

    # Checked here by plant_sim's own field, not 6 s into the flight by plant_sim.
    PLANT_FIELDS['real_time_factor'].parse(args.real_time_factor, '--real-time-factor')
    recorder_args = _check_recording(args, case_file, controller_file, flight_file, out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plan = FlightPlan(Path(case_file).resolve(), Path(controller_file).resolve(),
                      Path(flight_file).resolve(), out.resolve(),
                      Path(vehicle_file).resolve() if vehicle_file else None,
                      lockstep=not args.free_running, real_time_factor=args.real_time_factor,
                      extra={**(extra or {}), 'recorder': recorder_args},
                      commands=commands or {})
    how = 'one process' if args.composed else 'one process per node'
    from quad_ftc.analysis.progress import Progress
    from quad_ftc.graph.environment import flight_domain
    domain_id, domain_text = _flight_domain(args)
    try:
        with flight_domain(domain_id) as domain:
            if domain_id is None:
                domain_text += f' ({domain}, claimed)'
            print(f'flying {label} through the node graph ({how}, {domain_text}) ...',
                  file=sys.stderr)
            wall_s = _fly_in(args, plan, domain, Progress(1.0, label))
    except RecordingFailed as exc:   # one line: the cause, the bag, what was kept
        raise UserError(str(exc)) from None
    except (FlightError, RuntimeError, TimeoutError) as exc:
        raise UserError(f'flight failed: {exc}\npartial bag: {out}') from None
    try:
        summary = validate_bag(out)
        flight = read_flight(out)
    except BagError as exc:
        raise UserError(f'the bag is not valid: {exc}') from None
    card = scorecard(flight.log, load_vehicle(vehicle_file), flight.case_name,
                     flight.controller_name, wall_s, has_network=flight.has_network)
    card['bag'] = str(out)
    card['bag_messages'] = summary['messages']
    if flight.parameter_changes:
        card['parameter_changes'] = flight.parameter_changes
    print(f'bag: {out} ({summary["messages"]} messages, valid), node logs: {out}.logs/',
          file=sys.stderr)
    return card


def _fly_in(args, plan, domain, bar):
    """Fly ``plan`` in ``domain`` (one process per node, or composed); return the wall time."""
    from quad_ftc.launcher import fly
    with bar:
        if args.composed:
            from quad_ftc.ros.composed import fly_composed
            wall_s = fly_composed(plan, domain_id=domain, timeout_s=args.timeout, progress=bar)
        else:
            wall_s = fly(plan, domain_id=domain, timeout_s=args.timeout, progress=bar)
        bar.update(1.0)
    return wall_s


def _check_recording(args, case_file, controller_file, flight_file, out):
    """Return the recorder's bag options; refuse a flight whose bag the disk cannot hold."""
    from quad_ftc.recording import check_space, recorder_options
    compression, recorder_args = recorder_options(args)
    if not args.no_space_check:
        check_space(out, load_case(case_file).duration_s, load_flight(flight_file),
                    compression, load_controller(controller_file).law)
    return recorder_args


def _fly(args):
    from quad_ftc.launcher import default_flight_file, default_out
    case, controllers, _, _ = _resolve(args)
    if args.out and len(controllers) > 1:
        raise UserError('--out names one bag: give one --controller with it')
    commands = {law: _node_commands(args, law) for law in {c.law for c in controllers}}
    cards = [_fly_one(args, case.source, controller.source,
                      args.flight or default_flight_file(), args.vehicle,
                      Path(args.out) if args.out else default_out(case.name, controller.law),
                      f'{case.name} with {controller.law}' + ''.join(
                          f', {n}: {argv[0]}' for n, argv in commands[controller.law].items()),
                      commands=commands[controller.law])
             for controller in controllers]
    _print_cards(cards, args.json)
    if not args.json:
        for card in cards:
            print(f'{card["controller"]} bag: {card["bag"]}')
    if args.report is not None:
        page, _ = _write_report([card['bag'] for card in cards], args.report)
        print(f'report: {page}', file=sys.stderr if args.json else sys.stdout)
    return _exit_status(args, cards)


def _node_commands(args, law):
    """Map each ``--node NAME=COMMAND`` to its argv: programs flown in nodes' places.

    Anything else is refused in one line naming what is wrong.
    """
    import shlex

    from quad_ftc.node_list import flight_nodes
    nodes = [n for n in flight_nodes(law) if n != 'plant_sim']
    commands = {}
    for text in args.node or ():
        name, sep, command = text.partition('=')
        try:
            argv = shlex.split(command)
        except ValueError as exc:
            raise UserError(f'--node {text}: {exc}') from None
        if not sep or not argv:
            raise UserError(f'--node {text}: expected NAME=COMMAND, e.g. '
                            "--node attitude_controller='./my_node --ros-args -p kp:=400.0'")
        if name == 'plant_sim':
            raise UserError('--node plant_sim: plant_sim is the lockstep itself and cannot be '
                            'replaced (docs/protocol.md)')
        if name not in nodes:
            raise UserError(f'--node {name}: not a node of a {law} flight (one of: '
                            f'{", ".join(nodes)})')
        if name in commands:
            raise UserError(f'--node {name}: given twice')
        commands[name] = argv
    if commands and args.composed:
        raise UserError('--node runs a program in its own process: not with --composed')
    return commands


def _rerun(args):
    import tempfile

    from quad_ftc.analysis.provenance import (describe_change, parameter_changes, replayed_faults,
                                              scenario_files)
    from quad_ftc.bag import BagError, open_bag
    from quad_ftc.launcher import default_out
    try:
        with open_bag(args.bag) as bag:
            custom = dict(bag.custom_data)
            changes = parameter_changes(bag, custom)
        # The faults set at run time fly again at the ticks they acted; other runtime
        # changes (gains) are the recorded controller's, and are named, not replayed.
        fault_args, others = replayed_faults(custom, changes)
        for change in others:
            print(f'quad-ftc: rerun: not replayed: runtime change {describe_change(change)}',
                  file=sys.stderr)
        with tempfile.TemporaryDirectory() as tmp:
            case_file, flight_file, recorded, vehicle = scenario_files(custom, args.bag, tmp)
            controller = load_controller(args.controller) if args.controller else \
                load_controller(recorded)
            case = load_case(case_file)
            out = Path(args.out) if args.out else default_out(case.name, controller.law)
            card = _fly_one(args, case_file, controller.source, flight_file, vehicle,
                            out, f'{case.name} (from {args.bag}) with {controller.law}',
                            extra={'fault_injector': fault_args} if fault_args else None)
    except BagError as exc:
        raise UserError(str(exc)) from None
    _print_cards([card], args.json)
    return _exit_status(args, [card])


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
    _print_cards(cards, args.json)
    return _exit_status(args, cards)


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


def _write_report(bags, out_dir):
    """Write the report of ``bags`` into ``out_dir`` (default beside the first bag).

    Returns (page, figure count).
    """
    from quad_ftc.analysis.report import default_report_dir, write_report
    from quad_ftc.bag import BagError
    out = Path(out_dir) if out_dir else default_report_dir(bags[0])
    if out.exists() and not out.is_dir():
        raise UserError(f'{out} exists and is not a directory (the report needs one)')
    try:
        page, figures, _ = write_report(bags, out)
    except BagError as exc:
        raise UserError(str(exc)) from None
    return page, sum(len(f) for f in figures.values())


def _report(args):
    page, count = _write_report(args.bags, args.out)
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


# -- campaigns ---------------------------------------------------------------------------

def _campaign_run(args):
    import os

    from quad_ftc.analysis.progress import Progress
    from quad_ftc.campaign.run import (CampaignError, default_out_dir,
                                       ESTIMATED_DRONE_S_PER_WORKER_S, run_campaign)
    from quad_ftc.campaign.spec import load_campaign
    if args.workers is not None and args.workers < 1:
        raise UserError(f'--workers {args.workers}: expected at least 1')
    if args.batch_flights is not None and args.batch_flights < 1:
        raise UserError(f'--batch-flights {args.batch_flights}: expected at least 1')
    campaign = load_campaign(args.file)
    out = Path(args.out) if args.out else default_out_dir(campaign)
    workers = args.workers or os.cpu_count() or 1
    seconds = campaign.simulated_seconds()
    how = f'on the Dask cluster at {args.scheduler}' if args.scheduler else \
        f'on {workers} local worker{"s" if workers > 1 else ""}'
    estimate = '' if args.scheduler else \
        f', about {seconds / (ESTIMATED_DRONE_S_PER_WORKER_S * workers):.0f} s'
    print(f'campaign {campaign.name}: {len(campaign)} flights, {seconds:.0f} simulated s'
          f'{estimate} {how}; results in {out}/', file=sys.stderr)
    try:
        with Progress(len(campaign), f'campaign {campaign.name}', unit='flights') as bar:
            table = run_campaign(campaign, out, workers=args.workers,
                                 scheduler=args.scheduler, progress=bar,
                                 log=lambda text: print(text, file=sys.stderr),
                                 batch_rows=args.batch_flights)
    except CampaignError as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        from quad_ftc.campaign.run import done_rows
        print(f'quad-ftc: interrupted: {len(done_rows(out))} of {len(campaign)} flights are '
              f'written in {out}/; run the same command again to finish', file=sys.stderr)
        return 130
    print(_outcome_summary(table))
    print(f'results: {out / "results.parquet"}')
    return 0


def _outcome_summary(table):
    """Outcome counts per controller, as a small text table."""
    from collections import Counter

    from quad_ftc.core.score.metrics import OUTCOMES
    counts = Counter(zip(table.column('controller').to_pylist(),
                         table.column('outcome').to_pylist()))
    controllers = list(dict.fromkeys(table.column('controller').to_pylist()))
    seen = [o for o in OUTCOMES if any(counts[(c, o)] for c in controllers)]
    width = max(len(c) for c in controllers + ['controller'])
    lines = ['controller'.ljust(width) + ''.join(o.rjust(15) for o in seen)]
    for c in controllers:
        lines.append(c.ljust(width) + ''.join(str(counts[(c, o)]).rjust(15) for o in seen))
    return '\n'.join(lines)


def _campaign_row(args, campaign, table):
    """Find the row --row or --worst names: (row index, its dict)."""
    rows = table.to_pylist()
    if getattr(args, 'worst', None):
        if args.worst not in table.column_names:
            metrics = [n for n in table.column_names if n.endswith(('_deg', '_m', '_s'))]
            raise UserError(f'--worst {args.worst}: not a column of the results (metrics: '
                            f'{", ".join(metrics)})')
        scored = [r for r in rows if isinstance(r[args.worst], (int, float))]
        if not scored:
            raise UserError(f'--worst {args.worst}: no row has a value')
        best = max(scored, key=lambda r: (r[args.worst], -r['row']))
        return best['row'], best
    if not 0 <= args.row < len(rows):
        raise UserError(f'--row {args.row}: the campaign has rows 0..{len(rows) - 1}')
    return args.row, rows[args.row]


def _load_results(directory):
    import pyarrow.parquet as pq
    from quad_ftc.campaign.run import CampaignError, load_resolved
    try:
        campaign = load_resolved(directory)
    except CampaignError as exc:
        raise UserError(str(exc)) from None
    results = Path(directory) / 'results.parquet'
    if not results.is_file():
        raise UserError(f'{directory}: no results.parquet yet (finish the campaign: quad-ftc '
                        'campaign run)')
    return campaign, pq.read_table(results)


def _write_row_files(campaign, row, out):
    """Write row ``row``'s case, controller, flight and vehicle files into ``out``."""
    import yaml
    scenario = campaign.scenario(row)
    out.mkdir(parents=True, exist_ok=True)
    files = {'case': (out / 'case.yaml', scenario.case),
             'controller': (out / 'controller.yaml',
                            {'/**': {'ros__parameters': scenario.controller_parameters}}),
             'flight': (out / 'flight.yaml', {'/**': {'ros__parameters': scenario.flight}}),
             'vehicle': (out / 'vehicle.yaml', scenario.vehicle)}
    for path, mapping in files.values():
        path.write_text(f'# Row {row} of campaign {campaign.name} ({scenario.hash})\n'
                        + yaml.safe_dump(mapping, sort_keys=False))
    return {name: path for name, (path, _) in files.items()}


def _campaign_case(args):
    campaign, table = _load_results(args.dir)
    row, _ = _campaign_row(args, campaign, table)
    files = _write_row_files(campaign, row, Path(args.out))
    print(f'row {row}: ' + ', '.join(str(p) for p in files.values()))
    print(f'quad-ftc sim --case {files["case"]} --controller {files["controller"]} '
          f'--flight {files["flight"]} --vehicle {files["vehicle"]}')
    return 0


def _campaign_fly(args):
    campaign, table = _load_results(args.dir)
    row, expected = _campaign_row(args, campaign, table)
    files = _write_row_files(campaign, row, Path(args.dir) / 'rows' / f'row_{row}')
    out = Path(args.out) if args.out else Path(args.dir) / 'rows' / f'row_{row}_bag'
    card = _fly_one(args, files['case'], files['controller'], files['flight'],
                    files['vehicle'], out, f'row {row} of campaign {campaign.name}')
    differ = [k for k, v in expected.items() if k in card and k != 'wall_time_s'
              and card[k] != v]
    _print_cards([card], args.json)
    if differ:
        print(f"the bag's scorecard differs from row {row} in: {', '.join(differ)}",
              file=sys.stderr)
        return 1
    print(f"the bag's scorecard equals row {row} of {args.dir}/results.parquet",
          file=sys.stderr)
    return 0


def _campaign_report(args):
    from quad_ftc.campaign.report import write_campaign_report
    campaign, table = _load_results(args.dir)
    out = Path(args.out) if args.out else Path(args.dir) / 'report'
    page, count = write_campaign_report(campaign, table, out)
    print(f'report: {page} ({count} figures)')
    return 0


def build_parser():
    """Build the argument parser (sub-commands)."""
    parser = argparse.ArgumentParser(
        prog='quad-ftc', description='Fault-tolerant quadrotor control (Nguyen & Hong 2019).')
    parser.add_argument('--version', action='version', version=f'quad_ftc {__version__}')
    commands = parser.add_subparsers(dest='command', required=True)

    sim = commands.add_parser('sim', help='fly a case offline and print its scorecard')
    sim.add_argument('--case', required=True,
                     help='a name under config/cases/ (case1..case6) or a YAML path')
    sim.add_argument('--controller', action='append',
                     help='nasmc, masmc, active_ftc or a parameter file; repeat to compare '
                          'side by side (default: masmc)')
    sim.add_argument('--flight', help='loop rates and position gains (default: '
                                      'config/flight.yaml)')
    sim.add_argument('--vehicle', help='vehicle parameters (default: config/vehicle.yaml)')
    sim.add_argument('--json', action='store_true',
                     help='print the scorecard as JSON (a list if several controllers)')
    _fail_on_loss(sim)
    sim.set_defaults(run=_simulate)

    fly = commands.add_parser('fly', help='fly a case through the ROS 2 node graph, record '
                                          'it to an MCAP bag and print its scorecard')
    _case_options(fly)
    fly.add_argument('--out', help='bag directory to create (default: bags/CASE_LAW_TIME)')
    fly.add_argument('--report', nargs='?', const='', metavar='DIR',
                     help='then write the report of the flights (figures, HTML page) into '
                          'DIR (default: FIRST_BAG.report)')
    _graph_options(fly)
    fly.add_argument('--node', action='append', metavar='NAME=COMMAND',
                     help='fly COMMAND (a program of yours, split as a shell would) in place '
                          "of node NAME, e.g. attitude_controller='./my_node --ros-args -p "
                          "kp:=400.0' (repeatable; docs/protocol.md says what it must do)")
    add_recording_arguments(fly)
    _fail_on_loss(fly)
    fly.set_defaults(run=_fly)

    rerun = commands.add_parser('rerun', help="fly a bag's recorded scenario again (same "
                                              'fault, same reference) with another controller')
    rerun.add_argument('bag', metavar='BAG')
    rerun.add_argument('--controller', help='nasmc, masmc, active_ftc or a parameter file '
                                            '(default: the recorded controller and gains)')
    rerun.add_argument('--out', help='bag directory to create (default: bags/CASE_LAW_TIME)')
    rerun.add_argument('--json', action='store_true', help='print the scorecard as JSON')
    _graph_options(rerun)
    add_recording_arguments(rerun)
    _fail_on_loss(rerun)
    rerun.set_defaults(run=_rerun)

    score = commands.add_parser('score', help='score recorded flights from their topics alone')
    score.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    score.add_argument('--json', action='store_true',
                       help='print the scorecard(s) as JSON (a list if several bags)')
    _fail_on_loss(score)
    score.set_defaults(run=_score)

    compare = commands.add_parser('compare', help="two bags' scorecards side by side, "
                                                  'with differences')
    compare.add_argument('bag_a', metavar='BAG_A')
    compare.add_argument('bag_b', metavar='BAG_B')
    compare.add_argument('--json', action='store_true')
    compare.set_defaults(run=_compare)

    report = commands.add_parser('report', help="the paper's figures and one self-contained "
                                                'HTML page from bags (same-case bags '
                                                'overlaid)')
    report.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    report.add_argument('--out', help='directory for the PNGs and report.html (default: '
                                      'FIRST_BAG.report next to the first bag)')
    report.set_defaults(run=_report)

    replay = commands.add_parser('replay', help='republish a bag with its recorded QoS and '
                                                '/clock from bag time (for use_sim_time '
                                                'nodes, RViz, PlotJuggler)')
    add_replay_arguments(replay)
    replay.set_defaults(run=_replay)

    campaign = commands.add_parser('campaign', help='fault-tolerance campaigns: thousands of '
                                                    'flights over faults and model errors')
    campaign_commands = campaign.add_subparsers(dest='campaign_command', required=True)
    run = campaign_commands.add_parser('run', help='fly every row of a campaign file (resumes '
                                                   'where an earlier run stopped)')
    run.add_argument('file', metavar='FILE', help='a name under config/campaigns/ or a path')
    run.add_argument('--out', help='results directory (default: campaigns/NAME)')
    run.add_argument('--workers', type=int, help='local worker processes (default: every '
                                                 'core)')
    run.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                     help='run on this Dask distributed scheduler instead of local workers')
    run.add_argument('--batch-flights', type=int, metavar='N',
                     help='flights per batch, the unit that lands on disk (default: about '
                          '10 simulated minutes)')
    run.set_defaults(run=_campaign_run)
    for name, helptext in (('case', "write a row's case, controller, flight and vehicle files "
                                    '(quad-ftc sim on them reproduces the row)'),
                           ('fly', 'fly a row through the ROS 2 node graph to a bag and check '
                                   'its scorecard equals the row')):
        sub = campaign_commands.add_parser(name, help=helptext)
        sub.add_argument('dir', metavar='DIR', help='a campaign results directory')
        which = sub.add_mutually_exclusive_group(required=True)
        which.add_argument('--row', type=int, help='row index')
        which.add_argument('--worst', metavar='METRIC',
                           help='the row with the largest value of this column')
        if name == 'case':
            sub.add_argument('--out', required=True, help='directory for the four files')
            sub.set_defaults(run=_campaign_case)
        else:
            sub.add_argument('--out', help='bag directory (default: DIR/rows/row_K_bag)')
            sub.add_argument('--json', action='store_true')
            _graph_options(sub)
            add_recording_arguments(sub)
            sub.set_defaults(run=_campaign_fly)
    creport = campaign_commands.add_parser('report', help='envelope figures and one HTML page')
    creport.add_argument('dir', metavar='DIR', help='a campaign results directory')
    creport.add_argument('--out', help='report directory (default: DIR/report)')
    creport.set_defaults(run=_campaign_report)

    bag = commands.add_parser('bag', help='bag tools')
    bag_commands = bag.add_subparsers(dest='bag_command', required=True)
    repair = bag_commands.add_parser('repair', help='rewrite a truncated bag into a valid one '
                                                    'with every complete chunk')
    repair.add_argument('bag', metavar='BAG')
    repair.add_argument('--out', help='write the repaired bag here (default: in place)')
    repair.set_defaults(run=_bag_repair)
    return parser


def _fail_on_loss(sub):
    sub.add_argument('--fail-on-loss', action='store_true',
                     help=f'exit with status {EXIT_LOST_CONTROL} if an outcome is lost_altitude, '
                          'lost_attitude, crashed or diverged (for scripts; default: 0 for '
                          'every flight that ran)')


def _flight_domain(args):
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


def _graph_options(sub):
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


def _case_options(sub):
    sub.add_argument('--case', required=True,
                     help='a name under config/cases/ (case1..case6) or a YAML path')
    sub.add_argument('--controller', action='append',
                     help='nasmc, masmc, active_ftc or a parameter file (default: masmc)')
    sub.add_argument('--flight', help='loop rates and position gains (default: '
                                      'config/flight.yaml)')
    sub.add_argument('--vehicle', help='vehicle parameters (default: config/vehicle.yaml)')
    sub.add_argument('--json', action='store_true', help='print the scorecard as JSON')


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


if __name__ == '__main__':
    sys.exit(main())
