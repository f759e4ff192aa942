"""A Foxglove WebSocket protocol client (the ``websockets`` package), as the Foxglove app."""

from __future__ import annotations

import json
import struct
import time
from typing import Any, Callable

from rosbags.typesys import get_typestore, Stores
from websockets.sync.client import connect

#: The subprotocol of foxglove-sdk servers (foxglove_bridge 3.x too).
SUBPROTOCOL = 'foxglove.sdk.v1'
TYPESTORE = get_typestore(Stores.ROS2_KILTED)
_MESSAGE_DATA, _TIME = 0x01, 0x02
#: The most frames taken between two checks of a condition.
_DRAIN = 10_000


class FoxgloveClient:
    """Connects, keeps the advertised channels, the messages per topic, times and statuses."""

    def __init__(self, url: str, timeout: float = 30.0) -> None:
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout).__enter__()
        self.server_info: dict[str, Any] = {}
        self.channels: dict[str, dict[str, Any]] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {}
        self.times: list[int] = []
        self.statuses: list[dict[str, Any]] = []
        self.answers: dict[str, list[dict[str, Any]]] = {}
        self._subscriptions: dict[int, str] = {}
        self._request = 0

    def close(self) -> None:
        self.ws.__exit__(None, None, None)

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _receive(self, timeout: float) -> bool:
        """Take one frame (waiting ``timeout`` s at most); return whether there was one."""
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        if isinstance(frame, bytes):
            if frame[0] == _MESSAGE_DATA:
                subscription, log_ns = struct.unpack_from('<IQ', frame, 1)
                topic = self._subscriptions[subscription]
                self.messages.setdefault(topic, []).append((log_ns, frame[13:]))
            elif frame[0] == _TIME:
                self.times.append(struct.unpack_from('<Q', frame, 1)[0])
            return True
        message = json.loads(frame)
        op = message.get('op')
        if op == 'serverInfo':
            self.server_info = message
        elif op == 'advertise':
            for channel in message['channels']:
                self.channels[channel['topic']] = channel
        elif op == 'status':
            self.statuses.append(message)
        elif op == 'parameterValues':
            self.answers[message.get('id', '')] = message['parameters']
        return True

    def wait_for(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        """Receive until ``condition()`` holds; fail naming ``what`` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f'no {what} within {timeout} s; channels '
                                     f'{sorted(self.channels)}, messages '
                                     f'{ {t: len(m) for t, m in self.messages.items()} }, '
                                     f'statuses {self.statuses}')
            # Everything that has come before the condition is asked again: the full-rate
            # topics bring over a thousand frames a second, and a client that takes one per
            # check falls behind, fills the connection's queue, stops reading, misses the
            # server's pong and is closed (keepalive ping timeout).
            taken = 0
            while self._receive(0.2 if taken == 0 else 0.0) and taken < _DRAIN:
                taken += 1

    def subscribe(self, topics: list[str]) -> None:
        """Subscribe to ``topics`` (advertised already)."""
        subscriptions = []
        for topic in topics:
            ident = len(self._subscriptions) + 1
            self._subscriptions[ident] = topic
            subscriptions.append({'id': ident, 'channelId': self.channels[topic]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))

    def latest(self, topic: str) -> Any:
        """Return the last message of ``topic`` decoded, or None before the first."""
        messages = self.messages.get(topic)
        if not messages:
            return None
        return TYPESTORE.deserialize_cdr(messages[-1][1], self.channels[topic]['schemaName'])

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        """Return the messages of ``topic`` decoded with its advertised schema name."""
        type_name = self.channels[topic]['schemaName']
        return [(log_ns, TYPESTORE.deserialize_cdr(data, type_name))
                for log_ns, data in self.messages.get(topic, [])]

    def _ask(self, message: dict[str, Any], timeout: float) -> list[dict[str, Any]]:
        self._request += 1
        ident = f'request{self._request}'
        self.ws.send(json.dumps({**message, 'id': ident}))
        self.wait_for(lambda: ident in self.answers, timeout, f'answer to {message["op"]}')
        return self.answers[ident]

    def get_parameters(self, names: list[str], timeout: float = 60.0) -> dict[str, Any]:
        """Return the server's values of ``names`` (empty: all)."""
        answer = self._ask({'op': 'getParameters', 'parameterNames': names}, timeout)
        return {p['name']: p.get('value') for p in answer}

    def set_parameters(self, values: dict[str, Any], timeout: float = 60.0) -> dict[str, Any]:
        """Set ``values``; return the values the server answers with."""
        answer = self._ask({'op': 'setParameters', 'parameters': [
            {'name': name, 'value': value} for name, value in values.items()]}, timeout)
        return {p['name']: p.get('value') for p in answer}
