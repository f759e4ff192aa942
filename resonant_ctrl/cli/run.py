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
any fails the run (exit 1). The checks are :mod:`resonant_ctrl.study.run_checks`.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import tempfile
from typing import TYPE_CHECKING

from resonant_ctrl.config import default_config, parse_overrides
from resonant_ctrl.graph import plan_graph, Supervisor
from resonant_ctrl.graph.plan import LIVE_PORT, SKIPPABLE_NODES
from resonant_ctrl.graph.transport import describe_transport
from resonant_ctrl.params import EXPERIMENTS, MODES

if TYPE_CHECKING:  # the checks import the analysis and the model: only after a run
    from resonant_ctrl.study.run_checks import RunCheck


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
    parser.add_argument('--compose', action='store_true',
                        help='run trajectory, ik, controller and motor_sim in one process, as '
                             'a component container (resonant_ctrl.nodes.container); the '
                             'recorder stays in its own (docs/performance.md)')
    parser.add_argument('--experiment', choices=[e for e in EXPERIMENTS if e != 'none'],
                        default=None,
                        help='an identification experiment: the controller adds this '
                             'excitation to its outputs while it tracks (-p controller:'
                             'experiment.amplitude/start/duration); then resonant-ctrl '
                             'identify BAG (docs/identification.md)')
    parser.add_argument('--live', type=int, nargs='?', const=LIVE_PORT, default=None,
                        metavar='PORT',
                        help='serve the run live to Foxglove (the live_view node: '
                             f'ws://127.0.0.1:PORT, default {LIVE_PORT}; 0 = any free port); '
                             'docs/visualisation.md')
    parser.add_argument('--live-params', action='store_true',
                        help="let the live view's clients set the nodes' parameters (off: "
                             'read only; refused beyond the loopback unless '
                             '-p live_view:allow_remote_parameters:=true)')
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
    if args.live_params and args.live is None:
        print('resonant-ctrl run: error: --live-params needs --live [PORT]', file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix='resonant_ctrl_') as work:
        try:
            overrides = parse_overrides(args.param)
            if args.experiment is not None:
                overrides.setdefault('controller', {})['experiment.kind'] = args.experiment
            plan = plan_graph(config, Path(work), args.mode, args.loops, args.bag,
                              args.domain_id, overrides=overrides,
                              namespace=args.namespace, skip=tuple(args.skip),
                              compose=args.compose, live=args.live,
                              live_params=args.live_params)
        except ValueError as error:
            print(f'resonant-ctrl run: error: {error}', file=sys.stderr)
            return 2
        print(f'[run] {args.mode}, {args.loops or "unlimited"} loops of {plan.period:.6f} s '
              f'({plan.duration:.3f} s), config {config}, ROS_DOMAIN_ID='
              f'{plan.nodes[0].env.get("ROS_DOMAIN_ID", "0")}, discovery '
              f'{describe_transport(plan.nodes[0].env)}'
              + (f', namespace {plan.namespace}' if plan.namespace != '/' else '')
              + (f', not starting {", ".join(args.skip)}' if args.skip else '')
              + (f', recording to {args.bag}' if args.bag else '')
              + (f', live view on port {args.live}' if args.live is not None else ''))
        warning = plan.bag_warning()
        if warning:
            print(f'[run] warning: {warning}')
        code = Supervisor(plan).run()
    from resonant_ctrl.study.run_checks import (
        check_lockstep_steps, check_realtime_bag, check_realtime_tracking, recorded_figures)
    if args.bag is not None:
        _report_bag(args.bag)
        if code == 0:
            code = _verdict(check_lockstep_steps(args.bag, plan.config, plan.namespace))
    if code == 0 and args.bag is not None:
        if args.no_analysis:
            code = (_verdict(check_realtime_bag(args.bag, plan.config))
                    if args.mode == 'realtime' else 0)
        else:
            code = _analyse(args.bag, args.report)  # fails a realtime run off the wall clock
            if code == 0 and args.mode == 'realtime':
                code = _verdict(check_realtime_tracking(
                    plan.config, *recorded_figures(_report_dir(args), args.bag)))
            if code == 0:
                _write_frames(args.bag)
    return code


def _verdict(check: RunCheck) -> int:
    """Print a check's lines; return the exit code it gives (0 or 1)."""
    for line in check.lines:
        print(line)
    return 0 if check.passed else 1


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
