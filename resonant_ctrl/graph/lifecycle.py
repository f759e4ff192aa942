"""
The run's lifecycle manager: brings the graph's managed nodes up through their lifecycle services.

``resonant-ctrl run`` starts the loop nodes with ``autostart:=false``; they come up
unconfigured (:mod:`resonant_ctrl.nodes.managed`). This manager, a participant of the run's
own process, waits for their ``~/change_state`` services, configures every node, then
activates them in :data:`ACTIVATION_ORDER`: the consumers first and the simulator, the source
of the states and of ``/clock``, last, so that no state is published before every node that
answers it is active. It follows each node's ``~/transition_event``, so a transition made from
outside (``ros2 lifecycle set /controller deactivate``) is seen and reported.

The service calls are what ``ros2 lifecycle set`` sends: ``lifecycle_msgs/srv/ChangeState``
with the transition's label.

The launch file (``launch/tracking.launch.py``) brings the nodes up in the same steps
(:func:`bring_up_steps`), with ``launch_ros`` ``ChangeState`` events chained by
``OnStateTransition`` handlers on the same transition events (:data:`TRANSITION_STATES`), and
starts them unconfigured with the same params file (:func:`write_unconfigured_start`).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import queue
import threading
import time
from typing import Any, Callable, Iterator, Mapping, Sequence

from resonant_ctrl.graph.transport import graph_transport
import yaml

#: The order of activation: the simulator last (see the module docstring).
ACTIVATION_ORDER = ('controller', 'ik', 'trajectory', 'motor_sim')
#: The primary states, and where each transition that this manager asks for ends.
PRIMARY_STATES = ('unconfigured', 'inactive', 'active', 'finalized')
GOAL_STATES = {'configure': 'inactive', 'activate': 'active', 'deactivate': 'inactive',
               'cleanup': 'unconfigured', 'shutdown': 'finalized'}
#: The bring-up transitions: the intermediate state a transition event leaves from, the state
#: it ends in on success, and the one it ends in on failure (an error goes through
#: ``errorprocessing`` to ``unconfigured``: the node's on_error).
TRANSITION_STATES = {'configure': ('configuring', 'inactive', 'unconfigured'),
                     'activate': ('activating', 'active', 'inactive')}
#: How long a node's lifecycle services may take to appear, and a transition to complete [s]
#: (a configure designs the controllers: seconds on a loaded 2-core machine).
SERVICE_TIMEOUT = 60.0
TRANSITION_TIMEOUT = 60.0


def bring_up_steps(names: Sequence[str]) -> list[tuple[str, str]]:
    """
    Return the ``(node, transition)`` steps that bring the managed ``names`` up, in order.

    Every node is configured, then every node activated, each in :data:`ACTIVATION_ORDER`
    (the simulator last); a step starts once the one before it has ended.
    """
    managed = [name for name in ACTIVATION_ORDER if name in names]
    return [(name, transition) for transition in ('configure', 'activate')
            for name in managed]


def write_unconfigured_start(params_file: Path) -> Path:
    """
    Write the params file that starts the managed nodes unconfigured (``autostart: false``).

    Beside ``params_file`` (the plan's), as ``lifecycle.yaml``; keyed by node, as the plan's
    file is, so that given after it, it overrides it (a ``/**`` key would not: the plan's
    ``/**/NODE`` one comes later in the merge). The plan's own file stays what a node
    started by hand (``--skip``) reads.
    """
    path = params_file.with_name('lifecycle.yaml')
    path.write_text(yaml.safe_dump({f'/**/{name}': {'ros__parameters': {'autostart': False}}
                                    for name in ACTIVATION_ORDER}))
    return path


@contextlib.contextmanager
def _environment(env: Mapping[str, str]) -> Iterator[None]:
    """Set ``env`` in this process while the participant is created, then restore it."""
    saved = dict(os.environ)
    os.environ.update(env)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


class LifecycleManager:
    """
    Drive managed nodes through their lifecycle services; follow their transition events.

    Parameters
    ----------
    names
        The nodes to manage (in the graph's namespace).
    namespace
        The graph's namespace (``/`` or ``/arm1``).
    env
        The environment of the graph's processes (domain, discovery range, transport).

    """

    def __init__(self, names: Sequence[str], namespace: str, env: Mapping[str, str]) -> None:
        """Join the graph (a participant of this process) and wire the clients."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from lifecycle_msgs.msg import TransitionEvent
        from lifecycle_msgs.srv import ChangeState, GetState
        self.names = list(names)
        #: ``(node, state)`` of the transitions that this manager did not ask for (``ros2
        #: lifecycle set`` beside the run).
        self.events: queue.Queue = queue.Queue()
        self._expected: dict[str, str] = {}
        self._context = Context()
        domain = int(env.get('ROS_DOMAIN_ID') or 0)
        with _environment({**env, **graph_transport(env)}):
            rclpy.init(args=[], context=self._context, domain_id=domain,
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node = rclpy.create_node(
                '_resonant_ctrl_run', namespace=namespace, context=self._context,
                start_parameter_services=False, enable_rosout=False,
                use_global_arguments=False)
        self._change: dict[str, Any] = {
            n: self.node.create_client(ChangeState, f'{n}/change_state') for n in self.names}
        # Ready with its change_state: the services a manager needs (ros2 lifecycle's too).
        self._get: dict[str, Any] = {
            n: self.node.create_client(GetState, f'{n}/get_state') for n in self.names}
        for name in self.names:
            self.node.create_subscription(
                TransitionEvent, f'{name}/transition_event',
                lambda msg, name=name: self._on_transition(name, msg), 10)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name='lifecycle', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: B902 - the context shut down while spinning
                if self._context.ok():
                    raise

    def _on_transition(self, name: str, msg: Any) -> None:
        label = msg.goal_state.label
        if label not in PRIMARY_STATES:
            return
        if self._expected.get(name) == label:
            del self._expected[name]  # the end of a transition this manager asked for
        else:
            self.events.put((name, label))

    def wait_for_services(self, alive: Callable[[], bool],
                          pause: Callable[[], None] = lambda: time.sleep(0.05),
                          timeout: float = SERVICE_TIMEOUT) -> list[str]:
        """
        Wait until every node's lifecycle services are there; return the missing ones.

        Stops early once ``alive()`` is false; ``pause()`` is called between the checks.
        """
        deadline = time.monotonic() + timeout
        missing = list(self.names)
        while missing and time.monotonic() < deadline and alive():
            missing = [n for n in missing if not (self._change[n].service_is_ready()
                                                  and self._get[n].service_is_ready())]
            if missing:
                pause()
        return missing

    def change_state(self, name: str, transition: str,
                     timeout: float = TRANSITION_TIMEOUT) -> bool:
        """Ask ``name`` for ``transition`` (``configure``, ``activate`` ...); return success."""
        from lifecycle_msgs.srv import ChangeState
        request = ChangeState.Request()
        request.transition.label = transition
        self._expected[name] = GOAL_STATES.get(transition, '')
        response = self._call(self._change[name], request, timeout)
        return response is not None and response.success

    def _call(self, client: Any, request: Any, timeout: float) -> Any:
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            client.remove_pending_request(future)
            return None
        return future.result()

    def close(self) -> None:
        """Leave the graph."""
        with contextlib.suppress(Exception):
            self._context.try_shutdown()
        self._thread.join(5.0)
        with contextlib.suppress(Exception):
            self._executor.shutdown()
            self.node.destroy_node()
