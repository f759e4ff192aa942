"""
``resonant-ctrl run``: start the whole graph as separate processes, record and analyse.

Example::

    resonant-ctrl run --mode lockstep --loops 5 --bag out/run1
    resonant-ctrl run --loops 3 -p motor_sim:initial_offset:=[0.2,0.2,0.2]
    resonant-ctrl run --namespace arm1 --bag out/arm1   # beside another graph, one domain
    resonant-ctrl run --skip controller --bag out/run1  # the controller runs on another host

The whole effective configuration is checked before any process starts (unknown keys, values
out of range, an unreachable path, an unwritable bag folder: exit code 2, nothing started).

After a realtime run the recorded states are checked against the recorder's clock
(:meth:`resonant_ctrl.analysis.timing.TimeBase.problem`, also by the analysis): an arm that did
not keep the wall clock fails the run (exit 1); so does a loop that tracked more than
:data:`~resonant_ctrl.study.model_check.REALTIME_ERROR_FACTOR` times worse than its own
configuration's closed loop with the recorded answer delay
(:func:`resonant_ctrl.study.model_check.check_tracking`). After a lockstep run of a planned
length the bag is checked: every step's reference, setpoint, state and command, and every
``/clock`` tick, once and in order (:mod:`resonant_ctrl.analysis.integrity`); a bag that misses
any fails the run (exit 1).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import tempfile
from typing import Any

from resonant_ctrl.config import default_config, parse_overrides
from resonant_ctrl.config.run import RunConfig
from resonant_ctrl.graph import GraphPlan, plan_graph, Supervisor
from resonant_ctrl.graph.plan import SKIPPABLE_NODES
from resonant_ctrl.graph.transport import describe_transport
from resonant_ctrl.params import MODES


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``run`` subcommand."""
    parser = subparsers.add_parser(
        'run', help='run the node graph (separate processes), record and analyse',
        description='Start trajectory, ik, controller, motor_sim (and mcap_logger with --bag) '
                    'as separate OS processes, stop after --loops loops, then analyse the bag.')
    parser.add_argument('--mode', choices=MODES, default='lockstep')
    parser.add_argument('--loops', type=int, default=5,
                        help='trajectory loops to run (0 = until Ctrl-C; default 5)')
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS 2 params file (default: config/tracking.yaml)')
    parser.add_argument('--bag', type=Path, default=None,
                        help='record to this rosbag2 directory (must not exist)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID for the graph, 0..232 (default: inherit '
                             'ROS_DOMAIN_ID, else 0); discovery stays on this host unless '
                             'ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise (docs/network.md)')
    parser.add_argument('--namespace', default='/',
                        help='ROS namespace of the graph, e.g. arm1: its topics become '
                             '/arm1/joint_states ..., and /clock and /diagnostics are remapped '
                             'to /arm1/clock and /arm1/diagnostics, so that several graphs run '
                             'side by side in one ROS domain (default: none)')
    parser.add_argument('--skip', action='append', default=[], metavar='NODE',
                        choices=SKIPPABLE_NODES,
                        help='do not start NODE (trajectory, ik or controller; repeatable): '
                             'it runs on another host in the same domain, and the run waits '
                             'for it as for its own nodes (docs/network.md)')
    add_override_argument(parser)
    parser.add_argument('--report', type=Path, default=None,
                        help='analysis output folder (default: <bag>_report)')
    parser.add_argument('--no-analysis', action='store_true', help='do not analyse the bag')
    parser.set_defaults(handler=run)
    return parser


def add_override_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``-p NODE:NAME:=VALUE`` (:func:`resonant_ctrl.config.parse_overrides`) to a command."""
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE:NAME:=VALUE',
                        help='override a parameter of one node (NAME:=VALUE for every node); '
                             'VALUE is YAML, e.g. -p controller:joint2.lambda:=0.03 or -p '
                             'motor_sim:encoder_counts_per_rev:=4096; repeatable')


def run(args: argparse.Namespace) -> int:
    """Run the graph; exit 0, 1 if a node failed, 2 for invalid arguments, 130 on Ctrl-C."""
    config = args.config or default_config()
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(f'resonant-ctrl run: error: --domain-id must be 0..232, got {args.domain_id}',
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix='resonant_ctrl_') as work:
        try:
            plan = plan_graph(config, Path(work), args.mode, args.loops, args.bag,
                              args.domain_id, overrides=parse_overrides(args.param),
                              namespace=args.namespace, skip=tuple(args.skip))
        except ValueError as error:
            print(f'resonant-ctrl run: error: {error}', file=sys.stderr)
            return 2
        print(f'[run] {args.mode}, {args.loops or "unlimited"} loops of {plan.period:.6f} s '
              f'({plan.duration:.3f} s), config {config}, ROS_DOMAIN_ID='
              f'{plan.nodes[0].env.get("ROS_DOMAIN_ID", "0")}, discovery '
              f'{describe_transport(plan.nodes[0].env)}'
              + (f', namespace {plan.namespace}' if plan.namespace != '/' else '')
              + (f', not starting {", ".join(args.skip)}' if args.skip else '')
              + (f', recording to {args.bag}' if args.bag else ''))
        warning = plan.bag_warning()
        if warning:
            print(f'[run] warning: {warning}')
        code = Supervisor(plan).run()
    if args.bag is not None:
        _report_bag(args.bag)
        if code == 0:
            code = _check_steps(args.bag, plan)
    if code == 0 and args.bag is not None:
        if args.no_analysis:
            code = _check_realtime(args.bag, plan.config) if args.mode == 'realtime' else 0
        else:
            code = _analyse(args.bag, args.report)  # fails a realtime run off the wall clock
            if code == 0 and args.mode == 'realtime':
                code = _check_tracking(plan.config,
                                       *_recorded_figures(_report_dir(args), args.bag))
            if code == 0:
                _write_frames(args.bag)
    return code


def _check_realtime(bag: Path, config: RunConfig) -> int:
    """Realtime without the analysis: the time-base and the tracking checks from the bag."""
    from resonant_ctrl.analysis.table import align, load_run, trajectory_period, tracking_table
    from resonant_ctrl.analysis.timing import control_timing, time_base
    run = load_run(bag)
    base = time_base(run)
    problem = base.problem() if base is not None else ''
    if problem:
        print(f'[run] FAILED: the simulated arm did not keep the wall clock: {problem}')
        return 1
    from resonant_ctrl.analysis.designs import recorded_designs
    aligned = align(run)
    table = tracking_table(aligned, *trajectory_period(run))
    control = control_timing(run)
    latency = control.latency_us if control is not None else None
    return _check_tracking(config, [loop.max_error_mm for loop in table.loops],
                           latency.p50 * 1e-6 if latency is not None else 0.0,
                           recorded_designs(run), aligned.t0_ns)


def _recorded_figures(report: Path, bag: Path) -> tuple[list[float], float, Any, int]:
    """Return a report's max tip error per loop [mm], median latency [s], designs and t0."""
    import json
    from resonant_ctrl.analysis.designs import bag_designs
    data = json.loads((report / 'report.json').read_text(encoding='utf-8'))
    latency = ((data['timing'].get('control') or {}).get('latency_us') or {}).get('p50')
    return ([loop['max_error_mm'] for loop in data['table']['loops']],
            latency * 1e-6 if latency is not None else 0.0, bag_designs(bag),
            int(data['table']['t0_ns']))


def _check_tracking(config: RunConfig, measured_mm: list[float], delay_s: float,
                    designs: Any = (), t0_ns: int = 0) -> int:
    """Realtime: fail (1) when the loop tracked far worse than its model (re-tunes included)."""
    from resonant_ctrl.analysis.designs import re_designs
    from resonant_ctrl.study.model_check import check_tracking
    check = check_tracking(config, measured_mm, delay_s, designs=re_designs(designs, t0_ns),
                           t0_ns=t0_ns)
    for loop, what in check.retunes:
        if what.startswith('reset'):
            print(f'[run] controller reset in loop {loop} ({what}): the model resets at the same '
                  'cycle')
        else:
            print(f'[run] re-tuned in loop {loop} ({what}): the model re-designs at the same '
                  'cycle')
    if check.unchecked:
        print(f'[run] not checked against the model {check.unchecked}')
    problem = check.problem()
    if problem:
        print(f'[run] FAILED: the realtime loop did not track as its configuration does: '
              f'{problem}')
        return 1
    if check.measured_mm:
        print('[run] realtime tracking within its model: ' + ', '.join(
            f'loop {k} {got:.4g} mm (model {model:.4g})' for k, (got, model) in
            enumerate(zip(check.measured_mm, check.model_mm), start=1)))
    return 0


def _report_dir(args: argparse.Namespace) -> Path:
    return args.report or args.bag.with_name(args.bag.name + '_report')


def _report_bag(bag: Path) -> None:
    """Say whether the bag was closed cleanly, or how much of it is readable."""
    import warnings
    from resonant_ctrl.bag.reader import BagReader
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            reader = BagReader(bag)
            count = reader.message_count
            truncated = reader.truncated
    except Exception as error:  # noqa: B902 - any reader failure is reported, not raised
        print(f'[run] the bag {bag} is not readable: {error}')
        return
    if truncated:
        print(f'[run] the bag {bag} was not closed cleanly: {count} messages are readable '
              '(up to its last complete chunk)')


def _check_steps(bag: Path, graph: GraphPlan) -> int:
    """Lockstep: fail (1) unless the bag holds every planned message of the step topics."""
    from resonant_ctrl.analysis.integrity import check_lockstep_bag, lockstep_plan
    plan = lockstep_plan(graph.config, graph.namespace)
    if plan is None or not plan.topics:
        return 0
    problems = check_lockstep_bag(bag, plan)
    for problem in problems:
        print(f'[run] FAILED: the lockstep bag {bag} is incomplete: {problem}')
    if problems:
        return 1
    print('[run] the bag holds every step of the run: ' + ', '.join(
        f'{plan.expected_count(t)} on {t}' for t in plan.topics))
    return 0


def _write_frames(bag: Path) -> None:
    """Write ``<bag>_frames`` (/tf, /tf_static for viewers); a failure is only reported."""
    from resonant_ctrl.analysis.frames import write_frames
    from resonant_ctrl.bag.reader import BagReadError
    from resonant_ctrl.bag.writer import BagWriteError
    try:
        result = write_frames(bag)
    except (BagReadError, BagWriteError, ValueError) as error:
        print(f'[run] warning: no frames bag for viewers: {error}')
        return
    print(f'[run] frames for viewers (/tf, /tf_static, /robot_description): {result.path}')


def _analyse(bag: Path, report: Path | None) -> int:
    from resonant_ctrl.cli import analyze
    out = report or bag.with_name(bag.name + '_report')
    return analyze.main([os.fspath(bag), '--out', os.fspath(out)])
