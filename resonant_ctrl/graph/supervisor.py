"""
Run the node processes of a plan: stream their logs, show progress, stop them in order.

The run ends when the simulator finishes (its ``finished:`` line, then exit 0 after the planned
number of steps). Then the graph is stopped (controller, trajectory, ik; the simulator is left
to exit by itself) and the logger last, so that it records everything and finalises the bag.
In lockstep with a bag the other nodes are stopped only once the logger says it has received
every planned step (its ``recorded every step:`` line, :data:`RECORDING_TIMEOUT` at most): a
reliable publisher that goes away takes the messages the recorder has not acknowledged yet
with it (re-sending waits for the next heartbeat, up to 3 s with Fast DDS's defaults).
In realtime mode the controller is stopped as soon as the simulator says it has finished, not
once its process has exited: that can take longer than the controller's ``stale_timeout``, and
its watchdog would report the joint states stale (ERROR) at the end of every realtime run.
Any node that exits on its own before that is a failure: the others are stopped the same way
and the run exits non-zero, naming the node.
"""

from __future__ import annotations

import math
from pathlib import Path
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import Any, IO

from resonant_ctrl.graph.lifecycle import (
    ACTIVATION_ORDER, bring_up_steps, LifecycleManager, SERVICE_TIMEOUT, write_unconfigured_start)
from resonant_ctrl.graph.plan import GraphPlan, LIVE_VIEW, LOGGER, NodeLaunch
from resonant_ctrl.status import parse_status

STOP_TIMEOUT = 10.0
#: The recorder writes what is still queued before it exits (``DRAIN_TIMEOUT`` of
#: nodes/mcap_logger.py, 20 s, plus closing the bag and rclpy): SIGTERM only after this [s].
LOGGER_STOP_TIMEOUT = 30.0
#: Lockstep: how long the other nodes keep running after the simulator finished, for the
#: recorder to receive every step [s] (it lags by seconds at most; a lost message never comes,
#: and ``resonant-ctrl run`` then reports it from the bag).
RECORDING_TIMEOUT = 15.0
#: After the last node stopped: how long its remaining output may take to arrive [s].
OUTPUT_TIMEOUT = 10.0
#: Below this much free space on the bag's file system the recording is failing.
LOW_FREE_BYTES = 64 * 1024
#: Linux: start each node through ``setpriv --pdeathsig SIGTERM`` so that it stops cleanly
#: even if the supervisor itself is killed (SIGKILL leaves no chance to stop the graph).
_SETPRIV = shutil.which('setpriv') if sys.platform.startswith('linux') else None


def describe_exit(code: int) -> str:
    """Return ``exited with code N`` or ``was killed by SIGNAME`` for a return code."""
    if code < 0:
        try:
            return f'was killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'was killed by signal {-code}'
    meaning = {2: ' (invalid configuration)', 3: ' (timeout: see its ERROR line)'}.get(code, '')
    return f'exited with code {code}{meaning}'


def _interrupt(signum: int, frame: Any) -> None:
    """Turn SIGTERM and SIGHUP into the Ctrl-C path: stop the graph in order."""
    raise KeyboardInterrupt


def _catch_termination() -> dict[int, Any]:
    """Handle SIGTERM and SIGHUP like SIGINT; return the previous handlers (main thread only)."""
    previous: dict[int, Any] = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        try:
            previous[sig] = signal.signal(sig, _interrupt)
        except ValueError:  # not the main thread: leave the handlers alone
            break
    return previous


def _ignore_sigint() -> Any:
    """Ignore SIGINT; return the previous handler (None outside the main thread)."""
    try:
        return signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:
        return None


class Supervisor:
    """
    Start, watch and stop the processes of a :class:`GraphPlan`.

    Parameters
    ----------
    plan
        What to start.
    out
        Where the prefixed logs and the progress line go.

    """

    def __init__(self, plan: GraphPlan, out: IO[str] = sys.stdout) -> None:
        """Prepare; nothing starts before :meth:`run`."""
        self.plan = plan
        self.out = out
        #: Each node's process (a composed process is there once per node).
        self.processes: dict[str, subprocess.Popen] = {}
        self.lines: queue.Queue = queue.Queue()
        self.failures: list[str] = []
        self.sim_time = 0.0
        self.rtf = math.nan
        self._tty = hasattr(out, 'isatty') and out.isatty()
        self._progress_shown = False
        self._disk_checked = 0.0
        self.disk_full = False
        #: The simulator printed its ``finished:`` line (it exits by itself).
        self.sim_finished = False
        #: The recorder printed its ``recorded every step:`` line (lockstep).
        self.recorded_every_step = False
        self._readers: list[threading.Thread] = []
        #: What each graph node said of its scheduling.
        self.scheduling: dict[str, str] = {}
        #: The lifecycle manager of the loop nodes this run starts.
        self.lifecycle: LifecycleManager | None = None

    # -- processes ------------------------------------------------------------------------

    def _start(self) -> None:
        width = max(len(n) for launch in self.plan.nodes for n in launch.node_names)
        managed = self._write_unconfigured_start() if self.plan.managed else None
        for launch in self.plan.nodes:
            command = list(launch.command)
            if managed and any(n in ACTIVATION_ORDER for n in launch.node_names):
                command += ['--params-file', str(managed)]  # see _bring_up
            if _SETPRIV:
                command = [_SETPRIV, '--pdeathsig', 'SIGTERM', '--'] + command
            process = subprocess.Popen(
                command, env=launch.env, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, bufsize=1,
                start_new_session=True)
            for name in launch.node_names:  # a composed process: one entry per node
                self.processes[name] = process
            reader = threading.Thread(target=self._read, daemon=True,
                                      args=(launch, width, process.stdout))
            reader.start()
            self._readers.append(reader)

    def _write_unconfigured_start(self) -> Path:
        """Write the params file that starts the managed nodes unconfigured (see _bring_up)."""
        return write_unconfigured_start(self.plan.params_file)

    def _read(self, launch: NodeLaunch, width: int, stream: IO[str]) -> None:
        """Queue each line with its node: a composed process prefixes it (``[controller] ``)."""
        prefixes = {f'[{n}] ': n for n in launch.members}
        for line in stream:
            name = launch.name
            if prefixes and line.startswith('['):
                head = line[:line.find('] ') + 2]
                # The logger's name: the node's, after its namespace (arm1.controller).
                node = prefixes.get('[' + head[1:].rsplit('.', 1)[-1])
                if node is not None:
                    name, line = node, line[len(head):]
            self.lines.put((name.ljust(width), line.rstrip('\n')))

    def _stop(self, names: list[str]) -> None:
        for name in names:
            process = self.processes.get(name)
            if process is None or process.poll() is not None:
                continue
            steps: list[tuple[signal.Signals | None, float]] = [
                (signal.SIGINT, LOGGER_STOP_TIMEOUT if name == LOGGER else STOP_TIMEOUT),
                (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)]
            if name == 'motor_sim' and self.sim_finished:
                steps.insert(0, (None, STOP_TIMEOUT))  # exiting by itself: no signal first
            for sig, wait in steps:
                try:
                    if sig is not None:
                        process.send_signal(sig)
                    process.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    self._print(f'[run] {name} did not ' + (
                        f'stop on {sig.name}' if sig is not None else 'exit after finishing'))
                except ProcessLookupError:
                    break
            if process.returncode not in (0, -signal.SIGINT):
                self.failures.append(f'{name} {describe_exit(process.returncode)} on stop')

    def _stop_all(self, first: list[str]) -> None:
        # The controller first: once the simulator has stopped, its watchdog would report
        # the joint states stale while it waits for its turn (see the module docstring).
        order = first + [n for n in ('controller', 'trajectory', 'ik', 'motor_sim')
                         if n not in first] + [LIVE_VIEW, LOGGER]
        self._stop([n for n in order if n in self.processes])

    # -- output ---------------------------------------------------------------------------

    def _print(self, text: str) -> None:
        if self._progress_shown and self._tty:
            self.out.write('\r\033[K')
            self._progress_shown = False
        self.out.write(text + '\n')
        self.out.flush()

    def _show_progress(self) -> None:
        period, loops = self.plan.period, self.plan.loops
        loop = min(int(self.sim_time / period) + 1, loops) if loops else int(
            self.sim_time / period) + 1
        text = (f'[run] loop {loop} of {loops or "∞"}, sim time {self.sim_time:.2f} s, '
                f'real-time factor {self.rtf:.2f}')
        if self._tty:
            self.out.write('\r\033[K' + text)
            self.out.flush()
            self._progress_shown = True
        else:
            self._print(text)

    def _drain(self, timeout: float) -> None:
        try:
            name, line = self.lines.get(timeout=timeout)
        except queue.Empty:
            return
        while True:
            node = name.strip()
            status = parse_status(line)
            kind = status.kind if status is not None else None
            if status is None:
                self._print(f'[{name}] {line}')
            elif kind == 'progress' and node == 'motor_sim':
                self.sim_time, self.rtf = status.sim_time, status.rtf
                self._show_progress()
            else:
                self._print(f'[{name}] {line}')
                if kind == 'finished' and node == 'motor_sim':
                    self.sim_finished = True
                elif kind == 'scheduling' and node != LOGGER:
                    self._scheduled(node, status.text)
                elif kind == 'recording_failed' and node == LOGGER:
                    self._recording_failed(status.text)
                elif kind == 'recorded_every_step' and node == LOGGER:
                    self.recorded_every_step = True
            try:
                name, line = self.lines.get_nowait()
            except queue.Empty:
                return

    def _scheduled(self, name: str, what: str) -> None:
        """Print one line once every graph node has said what scheduling it got."""
        self.scheduling[name] = what
        graph = [n for launch in self.plan.nodes for n in launch.node_names
                 if n not in (LOGGER, LIVE_VIEW)]
        if self.plan.mode == 'realtime' and len(self.scheduling) == len(graph):
            self._print('[run] scheduling: ' + '; '.join(
                f'{n} {self.scheduling[n]}' for n in graph if n in self.scheduling))

    def _check_disk(self) -> None:
        """Report once when the bag's file system is (nearly) full."""
        bag = self.plan.bag
        now = time.monotonic()
        if bag is None or self.disk_full or now - self._disk_checked < 1.0:
            return
        self._disk_checked = now
        try:
            free = shutil.disk_usage(bag if bag.exists() else bag.parent).free
        except OSError:
            return
        if free < LOW_FREE_BYTES:
            self._disk_is_full(f'{free} bytes free')

    def _disk_is_full(self, why: str) -> None:
        self.disk_full = True
        bag = self.plan.bag
        self.failures.append(f'recording: the file system of {bag} is full')
        self._print(f'[run] ERROR: the file system of the bag {bag} is full ({why}): the '
                    'recording fails from here on; what was written before stays readable')

    def _recording_failed(self, error: str) -> None:
        """Report a failed bag write (the recorder's line); the run goes on, then exits 1."""
        if 'No space left on device' in error:
            if not self.disk_full:
                self._disk_is_full('no space left on device')
            return
        if not any(f.startswith('recording:') for f in self.failures):
            self.failures.append(f'recording: {error}')

    def _wait_for_the_recording(self) -> None:
        """
        Lockstep, the simulator finished: wait until the recorder has every planned step.

        Until then the trajectory, ik and the controller keep running, so that the messages
        the recorder still lacks can be re-sent (reliable streams). Returns early if the
        recorder stops; after :data:`RECORDING_TIMEOUT` it says so and the run goes on.
        """
        logger = self.processes.get(LOGGER)
        if self.plan.mode != 'lockstep' or logger is None or not self.plan.loops:
            return
        deadline = time.monotonic() + RECORDING_TIMEOUT
        while not self.recorded_every_step and logger.poll() is None:
            if time.monotonic() >= deadline:
                self._print(f'[run] the recorder has not received every step {RECORDING_TIMEOUT:g}'
                            ' s after the simulator finished: stopping the graph')
                return
            self._drain(0.1)
            self._check_disk()

    def _finish_output(self) -> None:
        """Print what the stopped nodes wrote last: read their output to its end."""
        deadline = time.monotonic() + OUTPUT_TIMEOUT
        for reader in self._readers:
            reader.join(max(0.0, deadline - time.monotonic()))
        while not self.lines.empty():
            self._drain(0.0)

    # -- the lifecycle --------------------------------------------------------------------

    def _bring_up(self) -> bool:
        """
        Configure, then activate, the managed nodes this run started; False if one failed.

        Through their lifecycle services (:class:`~resonant_ctrl.graph.lifecycle.
        LifecycleManager`), the simulator last. A node that exits meanwhile is left to the
        run's loop, which reports it.
        """
        managed = [n for n in ACTIVATION_ORDER if n in self.processes]
        if not managed or not self.plan.managed:
            return True
        started = time.monotonic()
        env = next(launch.env for launch in self.plan.nodes
                   if any(n in managed for n in launch.node_names))
        self.lifecycle = lifecycle = LifecycleManager(managed, self.plan.namespace, env)

        def alive() -> bool:
            return all(self.processes[n].poll() is None for n in managed)

        missing = lifecycle.wait_for_services(alive, pause=lambda: self._drain(0.05))
        if not alive():
            return True
        if missing:
            self.failures += [f'{n}: no lifecycle services (~/change_state) after '
                              f'{SERVICE_TIMEOUT:g} s' for n in missing]
            return False
        steps = bring_up_steps(managed)
        for number, (name, transition) in enumerate(steps, start=1):
            ok = lifecycle.change_state(name, transition)
            if not ok:
                self._drain(0.0)
                if alive():
                    self.failures.append(f'{name}: {transition} failed (see its ERROR line)')
                return not alive()
            if number < len(steps):
                self._drain(0.0)
        # Before the lines that came meanwhile: the simulator, active last, may already have
        # said it publishes its first step, and that follows from this.
        self._print(f'[run] lifecycle: {", ".join(managed)} active '
                    f'({time.monotonic() - started:.1f} s after the start)')
        return True

    def _report_transitions(self) -> None:
        """Report a transition that the run did not ask for (``ros2 lifecycle set``)."""
        lifecycle = self.lifecycle
        while lifecycle is not None and not lifecycle.events.empty():
            name, state = lifecycle.events.get_nowait()
            self._print(f'[run] {name} is {state} (a lifecycle transition from outside the '
                        'run)')

    # -- the run --------------------------------------------------------------------------

    def run(self) -> int:
        """
        Run the graph to the end; return 0, 1 (a node failed) or 130 (interrupted).

        Ctrl-C (or SIGTERM, SIGHUP) stops the simulator first, then the rest in order, and
        finalises the bag; so does a node that dies.
        """
        handlers = _catch_termination()
        try:
            return self._run()
        finally:
            for sig, handler in handlers.items():
                signal.signal(sig, handler)

    def _run(self) -> int:
        interrupted = False
        previous = None
        try:
            self._start()
            up = self._bring_up()
            while up:
                self._drain(0.1)
                self._report_transitions()
                self._check_disk()
                sim = self.processes['motor_sim'].poll()
                if sim is None and self.sim_finished and self.plan.mode == 'realtime':
                    # Stop the controller now, before its stale-state watchdog trips while the
                    # simulator exits (lockstep has no watchdog: wait for the exit as before).
                    break
                if sim is not None:
                    if sim != 0:
                        self.failures.append(f'motor_sim {describe_exit(sim)}')
                        self._print('[run] motor_sim stopped during the run: stopping the '
                                    'graph (logger last)')
                    elif self.sim_finished:
                        self._wait_for_the_recording()
                    break
                died = [(n, p.returncode) for n, p in self.processes.items()
                        if n != 'motor_sim' and p.poll() is not None]
                if died:
                    self.failures += [f'{n} {describe_exit(c)}' for n, c in died]
                    self._print(f'[run] {", ".join(n for n, _ in died)} stopped during the '
                                'run: stopping the graph (simulator first, logger last)')
                    break
        except KeyboardInterrupt:
            interrupted = True
            # A second Ctrl-C must not abandon the nodes half-stopped: the stop escalates to
            # SIGTERM and SIGKILL by itself.
            previous = _ignore_sigint()
            for sig in (signal.SIGTERM, signal.SIGHUP):
                signal.signal(sig, signal.SIG_IGN)
            self._print('[run] interrupted: stopping the graph (simulator first, logger last)')
        try:
            self._stop_all(['motor_sim'] if interrupted or self.failures else [])
        finally:
            if interrupted and previous is not None:
                signal.signal(signal.SIGINT, previous)
        reported = {failure.split(' ', 1)[0] for failure in self.failures}
        for launch in self.plan.nodes:
            process = self.processes[launch.node_names[0]]
            if (not reported & {launch.name, *launch.node_names}
                    and process.returncode not in (0, -signal.SIGINT, None)):
                self.failures.append(f'{launch.name} {describe_exit(process.returncode)}')
        if self.lifecycle is not None:  # once every node has stopped: no one sees it leave
            self.lifecycle.close()
        self._finish_output()
        for failure in self.failures:
            self._print(f'[run] FAILED: {failure}')
        if interrupted:
            return 130
        return 1 if self.failures else 0
