"""
Managed nodes: the graph's loop nodes follow the ROS 2 node lifecycle, as ros2_control's do.

==============  ==============================================================================
transition      what a :class:`ManagedNode` does
==============  ==============================================================================
(construction)  declares its parameters and validates them (a bad value: exit 2, as before)
configure       builds its core from the parameters and creates its publishers, subscriptions,
                timers and services (a ``ValueError``: the transition fails with that message
                on the log and the node stays unconfigured); process-wide real-time scheduling
activate        starts the 1 kHz loop thread (with its real-time scheduling); the inputs are
                answered from here on
deactivate      stops the loop; the inputs are ignored; the controller publishes zero volts once
cleanup         destroys what configure created; parameters may be changed, then configure again
shutdown        deactivate and cleanup, whatever applies
==============  ==============================================================================

With ``autostart`` (the default) :func:`resonant_ctrl.nodes.common.run_node` configures and
activates the node at start-up, so a standalone ``ros2 run`` comes up active as before; with
``autostart:=false`` it waits, unconfigured, for a lifecycle manager: ``resonant-ctrl run``
(:mod:`resonant_ctrl.graph.lifecycle`) or ``ros2 lifecycle set /controller configure``. The
lifecycle services (``~/change_state``, ``~/get_state`` ...) and ``~/transition_event`` are
rclpy's.

Inactive, a node still publishes its ``/diagnostics`` and answers its parameter services; its
latched topics (ω0, the robot description) are published at configure. A run-time parameter
change is checked against the specs in any state, and against the node (a design, a path) once
it is configured.
"""

from __future__ import annotations

from collections import deque
import traceback
from typing import Any, Callable, Sequence

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import QoSProfile
from resonant_ctrl.nodes.common import (
    declare_parameters, enter_realtime_scheduling, LoopThread, ParameterGuard,
    TakenSubscription)
from resonant_ctrl.params import ParamSpec
from resonant_ctrl.scheduling import RealtimeStatus

__all__ = ['ManagedNode', 'LifecycleError']

#: Lockstep: how many messages an inactive node holds for its next activation (10 s of one
#: 1 kHz input: the depth of the lockstep streams).
HELD_MESSAGES = 10000

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR


class LifecycleError(ValueError):
    """A start-up transition of a node with ``autostart`` failed; the message says why."""


class ManagedNode(LifecycleNode):
    """
    A lifecycle node of the graph: subclasses say what configure builds and what the loop is.

    A subclass implements :meth:`configure` (everything its old constructor built after the
    parameters), sets :attr:`loop_cycle` there if it has a realtime loop thread, checks
    :attr:`active` in its input callbacks, and may implement :meth:`check_change`,
    :meth:`activated` and :meth:`deactivated`. Entities that configure creates are destroyed
    by cleanup without the subclass listing them.
    """

    def __init__(self, name: str, specs: Sequence[ParamSpec]) -> None:
        """Declare and validate the parameters of ``specs``; nothing else is built yet."""
        super().__init__(name)
        self.values: dict[str, Any] = declare_parameters(self, specs)
        self.lockstep = self.values['mode'] == 'lockstep'
        self.guard = ParameterGuard(self, specs, self.values, self._check_change)
        self.scheduling = RealtimeStatus()
        #: Whether the node is configured (inactive or active), and active.
        self.configured = False
        self.active = False
        #: The 1 kHz path (realtime), run on a :class:`LoopThread` while active.
        self.loop_cycle: Callable[[], None] | None = None
        self.loop: LoopThread | None = None
        #: Why the last transition failed (the supervisor and autostart report it).
        self.transition_error = ''
        self._readers: list[TakenSubscription] = []
        self._held: deque[tuple[Callable[[Any], None], Any]] = deque(maxlen=HELD_MESSAGES)
        #: What configure created, by kind (``publisher`` ...): what cleanup destroys.
        self._created: dict[str, list[Any]] = {}

    # -- what a node implements -----------------------------------------------------------

    def configure(self) -> None:
        """Build the node from :attr:`values` (raise ``ValueError`` naming what is wrong)."""

    def check_change(self, values: dict[str, Any]) -> None:
        """Check (and apply) a run-time change of valid values; raise ``ValueError`` to refuse."""

    def activated(self) -> None:
        """Run once the node is active (its loop thread, if any, not started yet)."""

    def deactivated(self) -> None:
        """Run once the node is inactive (its loop thread stopped)."""

    def gated(self, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        """
        Return a subscription callback that calls ``callback`` while the node is active.

        Lockstep: a message that arrives while the node is configured but inactive is held
        (the last :data:`HELD_MESSAGES`) and handed to ``callback`` at the next activation, so
        that a graph whose node was deactivated resumes where it stopped: the step that
        arrived meanwhile is answered then, instead of the simulator waiting for it for ever.
        Realtime: it is ignored (a late input is useless to the loop).
        """
        def on_message(msg: Any) -> None:
            if self.active:
                callback(msg)
            elif self.lockstep and self.configured:
                self._held.append((callback, msg))
        return on_message

    def reader(self, msg_type: Any, topic: str, qos: QoSProfile,
               purpose: str) -> TakenSubscription:
        """Return a :class:`TakenSubscription` of this node, destroyed by cleanup."""
        reader = TakenSubscription(self, msg_type, topic, qos, purpose)
        self._readers.append(reader)
        return reader

    def release_reader(self, reader: TakenSubscription) -> None:
        """Destroy a reader of :meth:`reader` before cleanup."""
        reader.destroy()
        self._readers.remove(reader)

    # -- start-up without a manager -------------------------------------------------------

    def start_up(self) -> None:
        """
        With ``autostart``: configure and activate now (:func:`~.common.run_node` calls it).

        Raises
        ------
        LifecycleError
            If either transition fails; the message is the node's reason.

        """
        if not self.values['autostart']:
            self.get_logger().info('autostart is false: unconfigured, waiting for a lifecycle '
                                   'manager (ros2 lifecycle set ... configure)')
            return
        for label, trigger in (('configure', self.trigger_configure),
                               ('activate', self.trigger_activate)):
            if trigger() != SUCCESS:
                raise LifecycleError(f'{label} failed: {self.transition_error or "see above"}')

    # -- the transitions ------------------------------------------------------------------

    def _check_change(self, values: dict[str, Any]) -> None:
        if self.configured:
            self.check_change(values)

    def _entities(self) -> dict[str, list[Any]]:
        return {'publisher': list(self.publishers), 'subscription': list(self.subscriptions),
                'timer': list(self.timers), 'service': list(self.services),
                'client': list(self.clients)}

    def _guarded(self, label: str, step: Callable[[], None]) -> TransitionCallbackReturn:
        self.transition_error = ''
        try:
            step()
        except ValueError as error:  # a configuration the node cannot run with
            self.transition_error = str(error)
            self.get_logger().error(f'{label} failed: {error}')
            return FAILURE
        except Exception:  # noqa: B902 - rclpy would swallow it: say what failed
            self.transition_error = traceback.format_exc().strip().splitlines()[-1]
            self.get_logger().error(f'{label} failed: {traceback.format_exc()}')
            return ERROR
        return SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the node (:meth:`configure`); on failure release what it had built."""
        before = self._entities()
        result = self._guarded('configure', self._configure)
        self._created = {kind: [e for e in entities if not any(e is b for b in before[kind])]
                         for kind, entities in self._entities().items()}
        if result != SUCCESS:
            self._release()
        return result

    def _configure(self) -> None:
        self.configure()
        self.configured = True
        if self.loop_cycle is None:  # a loop thread gets its scheduling when it starts
            self.scheduling = enter_realtime_scheduling(self, self.values)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Answer the inputs from now on, and start the loop thread."""
        return self._guarded('activate', self._activate)

    def _activate(self) -> None:
        self.active = True
        self.activated()
        while self._held:
            callback, msg = self._held.popleft()
            callback(msg)
        if self.loop_cycle is not None:
            self.loop = LoopThread(self, self.values, self.loop_cycle)
            self.scheduling = self.loop.start()

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the loop thread and ignore the inputs."""
        return self._guarded('deactivate', self._deactivate)

    def _deactivate(self) -> None:
        self.active = False
        self.stop_loop()
        self.deactivated()

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure created."""
        return self._guarded('cleanup', self._release)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate and clean up, whichever applies."""
        if self.active:
            self._deactivate()
        self._release()
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything and go back to unconfigured."""
        self.active = False
        self._release()
        return SUCCESS

    def stop_loop(self) -> None:
        """Stop the loop thread, if one runs (the node stays active)."""
        if self.loop is not None:
            self.loop.stop()
            self.loop = None

    def _release(self) -> None:
        """Stop the loop, destroy the readers and every entity created since configure."""
        self.active = self.configured = False
        self._held.clear()
        self._stop_and_drop_readers()
        for kind, entities in self._created.items():
            destroy = getattr(self, f'destroy_{kind}')
            for entity in entities:
                destroy(entity)
        self._created = {}

    def destroy_node(self) -> None:
        """Stop the loop thread and destroy the readers, then the node (no transition)."""
        self.active = False
        self._stop_and_drop_readers()
        super().destroy_node()

    def _stop_and_drop_readers(self) -> None:
        self.stop_loop()
        for reader in self._readers:
            reader.destroy()
        self._readers.clear()
