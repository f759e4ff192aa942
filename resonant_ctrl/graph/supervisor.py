"""
Run the node processes of a plan: stream their logs, show progress, stop them in order.

The run ends when the simulator finishes (exit 0 after the planned number of steps). Then the
graph is stopped front to back (trajectory, ik, controller) and the logger last, so that it
records everything and finalises the bag. Any node that exits on its own before that is a
failure: the others are stopped the same way and the run exits non-zero, naming the node.
"""

from __future__ import annotations

import math
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from typing import IO

from resonant_ctrl.graph.plan import GraphPlan, LOGGER

_PROGRESS = re.compile(r'progress step=(\d+) sim_time=([0-9.]+) rtf=([0-9.]+)')
STOP_TIMEOUT = 10.0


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
        self.processes: dict[str, subprocess.Popen] = {}
        self.lines: queue.Queue = queue.Queue()
        self.failures: list[str] = []
        self.sim_time = 0.0
        self.rtf = math.nan
        self._tty = hasattr(out, 'isatty') and out.isatty()
        self._progress_shown = False

    # -- processes ------------------------------------------------------------------------

    def _start(self) -> None:
        width = max(len(n.name) for n in self.plan.nodes)
        for launch in self.plan.nodes:
            process = subprocess.Popen(
                launch.command, env=launch.env, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, bufsize=1,
                start_new_session=True)
            self.processes[launch.name] = process
            threading.Thread(target=self._read, args=(launch.name.ljust(width), process.stdout),
                             daemon=True).start()

    def _read(self, name: str, stream: IO[str]) -> None:
        for line in stream:
            self.lines.put((name, line.rstrip('\n')))

    def _stop(self, names: list[str]) -> None:
        for name in names:
            process = self.processes.get(name)
            if process is None or process.poll() is not None:
                continue
            for sig, wait in ((signal.SIGINT, STOP_TIMEOUT), (signal.SIGTERM, 3.0),
                              (signal.SIGKILL, 3.0)):
                try:
                    process.send_signal(sig)
                    process.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    self._print(f'[run] {name} did not stop on {sig.name}')
                except ProcessLookupError:
                    break
            if process.returncode not in (0, -signal.SIGINT):
                self.failures.append(f'{name} exited with code {process.returncode} on stop')

    def _stop_all(self, first: list[str]) -> None:
        order = first + [n for n in ('trajectory', 'ik', 'controller', 'motor_sim')
                         if n not in first] + [LOGGER]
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
            match = _PROGRESS.search(line) if name.strip() == 'motor_sim' else None
            if match:
                self.sim_time, self.rtf = float(match.group(2)), float(match.group(3))
                self._show_progress()
            else:
                self._print(f'[{name}] {line}')
            try:
                name, line = self.lines.get_nowait()
            except queue.Empty:
                return

    # -- the run --------------------------------------------------------------------------

    def run(self) -> int:
        """
        Run the graph to the end; return 0, 1 (a node failed) or 130 (interrupted).

        Ctrl-C stops the simulator first, then the rest in order, and finalises the bag.
        """
        self._start()
        interrupted = False
        try:
            while True:
                self._drain(0.1)
                sim = self.processes['motor_sim'].poll()
                if sim is not None:
                    if sim != 0:
                        self.failures.append(f'motor_sim exited with code {sim}')
                    break
                died = [(n, p.returncode) for n, p in self.processes.items()
                        if n != 'motor_sim' and p.poll() is not None]
                if died:
                    self.failures += [f'{n} exited with code {c}' for n, c in died]
                    break
        except KeyboardInterrupt:
            interrupted = True
            self._print('[run] interrupted: stopping the graph')
        self._stop_all(['motor_sim'] if interrupted or self.failures else [])
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and not self.lines.empty():
            self._drain(0.05)
        for failure in self.failures:
            self._print(f'[run] FAILED: {failure}')
        if interrupted:
            return 130
        return 1 if self.failures else 0
