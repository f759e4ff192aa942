"""
The live view's Foxglove WebSocket server (foxglove-sdk): channels, latching, clock, parameters.

A :class:`LiveServer` offers ROS 2 topics as Foxglove channels (schema ``ros2msg``, messages
``cdr``: the serialized bytes as rmw gives them, nothing decoded), keeps the last message of
each latched topic and sends it again to a client that subscribes (the protocol has no
latching), broadcasts the graph's time (the Time capability) and answers the Parameters
capability through a :class:`ParameterBackend`. Parameter names are ROS's, prefixed by the
node's full name and a dot (``/controller.joint1.lambda``), as foxglove_bridge names them.

Setting parameters is off unless asked for: whoever reaches the port could retune the arm. A
server that would accept parameter changes beyond the loopback interface refuses to start
unless the user says so explicitly (:func:`check_exposure`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import ipaddress
import logging
import socket
import threading
import time
from typing import Any, Callable, Mapping, Protocol, Sequence

__all__ = ['check_exposure', 'coerce_value', 'is_loopback', 'LiveServer', 'ParameterBackend',
           'split_parameter_name', 'SET_PARAMETERS_OFF']

#: The status a client gets for a parameter change while setting is off.
SET_PARAMETERS_OFF = ('setting parameters is off in this live view: start it with '
                      'allow_parameters:=true (resonant-ctrl run --live-params)')


class ParameterBackend(Protocol):
    """Where the parameters live: the graph's nodes (:mod:`resonant_ctrl.nodes.live_view`)."""

    def get_values(self, names: Sequence[str]) -> dict[str, Any]:
        """Return the values of ``names`` (full names; empty: every parameter) that exist."""

    def set_values(self, values: Mapping[str, Any]) -> dict[str, str]:
        """Set ``values``; return the reason of each one refused (by full name)."""


def split_parameter_name(name: str) -> tuple[str, str]:
    """
    Split a full parameter name into the node and the parameter.

    Parameters
    ----------
    name
        ``/NODE.PARAMETER``, the node's full name (``/arm1/controller``: no dot) first.

    Returns
    -------
    tuple[str, str]
        The node's full name and the parameter's name (``joint1.lambda``).

    Raises
    ------
    ValueError
        If ``name`` does not start with ``/`` or has no parameter after the node.

    """
    node, dot, parameter = name.partition('.')
    if not name.startswith('/') or not dot or not parameter or node == '/':
        raise ValueError(f'parameter name {name!r} is not /NODE.PARAMETER (e.g. '
                         '/controller.joint1.lambda)')
    return node, parameter


def coerce_value(value: Any, current: Any) -> Any:
    """
    Return ``value`` as the type of ``current`` where JSON loses it (a whole float as an int).

    A client sends ``1`` for the double 1.0; ROS refuses an integer for a double parameter.
    Anything else is returned as it is, for the node to judge.
    """
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if (isinstance(current, list) and current and all(isinstance(v, float) for v in current)
            and isinstance(value, list)
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        return [float(v) for v in value]
    return value


def is_loopback(host: str) -> bool:
    """Return whether ``host`` (a name or an address) is on the loopback interface only."""
    if host == 'localhost':
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return all(ipaddress.ip_address(info[4][0]).is_loopback
                       for info in socket.getaddrinfo(host, None))
        except (socket.gaierror, ValueError):
            return False


def check_exposure(host: str, allow_set: bool, allow_remote: bool) -> None:
    """
    Refuse a server that would take parameter changes from beyond this host.

    Raises
    ------
    ValueError
        If ``allow_set`` and ``host`` is not loopback and not ``allow_remote``; the message
        says what to do.

    """
    if allow_set and not allow_remote and not is_loopback(host):
        raise ValueError(
            f'host {host!r} is reachable beyond this machine and setting parameters is on: '
            'anyone who reaches the port could retune the arm. Serve on 127.0.0.1, turn '
            'allow_parameters off, or set allow_remote_parameters:=true to accept it')


class _Throttle(logging.Filter):
    """Lets the same log line through once per ``period`` s (a client gone: one line per frame)."""

    def __init__(self, period: float = 10.0) -> None:
        super().__init__()
        self.period = period
        self.last: dict[str, float] = {}

    def filter(self, record: logging.LogRecord) -> bool:  # noqa: A003 - logging's name
        text = record.getMessage()
        now = time.monotonic()
        if now - self.last.get(text, -self.period) < self.period:
            return False
        self.last[text] = now
        return True


def _quiet_sdk_logging() -> None:
    """Print the SDK's own warnings (foxglove.*) on stderr, each line at most every 10 s."""
    logger = logging.getLogger('foxglove')
    if not logger.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter('foxglove: %(message)s'))
        handler.addFilter(_Throttle())
        logger.addHandler(handler)
        logger.setLevel(logging.WARNING)
        logger.propagate = False


@dataclass
class ServerCounts:
    """What the server did, for the node's diagnostics."""

    sent: dict[str, int] = field(default_factory=dict)
    """Messages logged per topic (while some client was subscribed)."""
    parameters_set: int = 0
    parameters_refused: int = 0


class LiveServer:
    """
    A Foxglove WebSocket server of ROS 2 topics, their latching, the clock and parameters.

    Parameters
    ----------
    host
        The address to listen on.
    port
        The port (0: any free port; :attr:`port` says which).
    name
        The server's name in its ``serverInfo``.
    backend
        Where the parameters live; None: no Parameters capability.
    allow_set
        Whether a client may change parameters (:func:`check_exposure` first).
    report
        Called with a line for the log when a client is refused something.

    Raises
    ------
    RuntimeError
        If the server cannot listen (the port taken, the address not this host's).

    """

    def __init__(self, host: str, port: int, name: str,
                 backend: ParameterBackend | None = None, allow_set: bool = False,
                 report: Callable[[str], None] = lambda line: None) -> None:
        """Start listening."""
        import foxglove
        from foxglove.websocket import Capability

        _quiet_sdk_logging()
        self._foxglove = foxglove
        self.parameters = backend
        self.allow_set = allow_set
        self.report = report
        self.counts = ServerCounts()
        self._channels: dict[str, Any] = {}
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._lock = threading.Lock()
        capabilities = [Capability.Time]
        if backend is not None:
            capabilities.append(Capability.Parameters)
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, capabilities=capabilities,
                server_listener=_listener(self), supported_encodings=['cdr'],
                context=self.context)
        except Exception as error:  # noqa: B902 - the SDK raises its own error types
            raise RuntimeError(f'cannot serve on {host}:{port}: {error}') from None

    @property
    def port(self) -> int:
        """Return the port the server listens on."""
        return int(self.server.port)

    def add_topic(self, topic: str, type_name: str, definition: str,
                  latched: bool = False) -> None:
        """Advertise ``topic`` of ROS type ``type_name`` (its ``ros2msg`` ``definition``)."""
        schema = self._foxglove.Schema(name=type_name, encoding='ros2msg',
                                       data=definition.encode())
        self._channels[topic] = self._foxglove.Channel(
            topic, schema=schema, message_encoding='cdr', context=self.context)
        self.counts.sent[topic] = 0
        if latched:
            self._latched.setdefault(topic, (b'', -1))

    def subscribed(self, topic: str) -> bool:
        """Return whether some client is subscribed to ``topic`` (else publishing is free)."""
        return bool(self._channels[topic].has_sinks())

    def publish(self, topic: str, data: bytes, log_ns: int) -> None:
        """Send one serialized message of ``topic`` to its subscribers, logged at ``log_ns``."""
        if topic in self._latched:
            with self._lock:
                self._latched[topic] = (data, log_ns)
        channel = self._channels[topic]
        if channel.has_sinks():
            channel.log(data, log_time=log_ns)
            self.counts.sent[topic] += 1

    def broadcast_time(self, stamp_ns: int) -> None:
        """Tell the clients the graph's time [ns] (the Time capability)."""
        self.server.broadcast_time(stamp_ns)

    def stop(self) -> None:
        """Stop serving (the clients are disconnected)."""
        self.server.stop()

    # -- called by the listener, on the server's thread -------------------------------------

    def _resend(self, topic: str) -> None:
        with self._lock:
            data, log_ns = self._latched.get(topic, (b'', -1))
        if data:
            self._channels[topic].log(data, log_time=log_ns)
            self.counts.sent[topic] += 1

    def _status(self, message: str, request_id: str | None) -> None:
        from foxglove.websocket import StatusLevel
        self.report(message)
        self.server.publish_status(message, StatusLevel.Error, id=request_id)

    def _parameters(self, values: Mapping[str, Any]) -> list[Any]:
        out = []
        for name, value in values.items():
            hint = None
            if isinstance(value, float):
                hint = self._foxglove.ParameterType.Float64
            elif (isinstance(value, list) and value
                  and all(isinstance(v, float) for v in value)):
                hint = self._foxglove.ParameterType.Float64Array
            out.append(self._foxglove.Parameter(name, value=value, type=hint))
        return out

    def _get(self, names: Sequence[str]) -> list[Any]:
        assert self.parameters is not None
        return self._parameters(self.parameters.get_values(list(names)))

    def _set(self, given: Mapping[str, Any], request_id: str | None) -> list[Any]:
        assert self.parameters is not None
        names = list(given)
        if not self.allow_set:
            self.counts.parameters_refused += len(names)
            self._status(SET_PARAMETERS_OFF, request_id)
            return self._get(names)
        current = self.parameters.get_values(names)
        wanted = {}
        refused = {}
        for name, value in given.items():
            if name in current:
                wanted[name] = coerce_value(value, current[name])
            else:
                refused[name] = 'no such parameter'
        refused.update(self.parameters.set_values(wanted) if wanted else {})
        self.counts.parameters_set += len(given) - len(refused)
        self.counts.parameters_refused += len(refused)
        if refused:
            self._status('; '.join(f'{name} refused: {reason}'
                                   for name, reason in refused.items()), request_id)
        return self._get(names)


def _listener(live: LiveServer) -> Any:
    """Return the server's callbacks (a ``ServerListener``), which run on its thread."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            if channel.topic in live._latched:
                live._resend(channel.topic)

        def on_get_parameters(self, client: Any, param_names: list[str],
                              request_id: str | None = None) -> list[Any]:
            try:
                return live._get(param_names)
            except Exception as error:  # noqa: B902 - a failure is the client's status
                live._status(f'cannot get parameters: {error}', request_id)
                return []

        def on_set_parameters(self, client: Any, parameters: list[Any],
                              request_id: str | None = None) -> list[Any]:
            given = {p.name: p.get_value() for p in parameters}
            try:
                return live._set(given, request_id)
            except Exception as error:  # noqa: B902 - a failure is the client's status
                live._status(f'cannot set parameters: {error}', request_id)
                return []

    return Listener()
