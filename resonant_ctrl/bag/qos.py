"""
QoS as data, without rclpy: the graph's profiles, the recording and replay rules, rosbag2's.

The graph's profiles (:data:`STREAM`, :data:`LATCHED`, :data:`REALTIME_STREAM`,
:data:`SAMPLED`, :data:`DIAGNOSTICS`) and a robot driver's (:data:`DRIVER_INPUT`,
:data:`DRIVER_OUTPUT`: the controller's ``input_qos: driver``, :func:`input_profile`,
:func:`command_profile`) are :class:`QosProfileData`; the nodes build their rclpy
profiles from them in one place (:func:`resonant_ctrl.nodes.common.rclpy_qos`). The recorder
subscribes with :func:`recording_subscription` of what the publishers offer and replay
re-offers :func:`replay_offer` of what was recorded; both go by one reliability test
(:func:`is_reliable`) and one durability test (:func:`is_transient_local`), and
:func:`compatible` is the middleware's matching rule between the two sides.

rosbag2 keeps the QoS offered by each publisher of a topic in ``offered_qos_profiles``: in
``metadata.yaml`` and in the MCAP channel metadata, as the same YAML string. Metadata version 8
(readable from Humble to Kilted) writes the enums as integers, the durations as ``sec``/``nsec``
and "infinite" as ``9223372036`` s ``854775807`` ns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Union

import yaml

#: rmw enum values (``rmw_qos_*_policy_e``), the integers that version 8 metadata stores.
HISTORY = {'system_default': 0, 'keep_last': 1, 'keep_all': 2, 'unknown': 3}
RELIABILITY = {
    'system_default': 0, 'reliable': 1, 'best_effort': 2, 'unknown': 3, 'best_available': 4,
}
DURABILITY = {
    'system_default': 0, 'transient_local': 1, 'volatile': 2, 'unknown': 3, 'best_available': 4,
}
LIVELINESS = {
    'system_default': 0, 'automatic': 1, 'manual_by_node': 2, 'manual_by_topic': 3,
    'unknown': 4, 'best_available': 5,
}

#: ``RMW_DURATION_INFINITE`` split the way rosbag2 writes it.
INFINITE = (9223372036, 854775807)

QosLike = Union['QosProfileData', Mapping[str, Any]]


def _enum(table: Mapping[str, int], name: str, value: Any) -> int:
    """
    Return the integer of a QoS enum given as int, name or an object with ``.value``.

    Parameters
    ----------
    table
        Names to integers for this policy.
    name
        Policy name, for the error message.
    value
        Integer, case-insensitive name (``'reliable'``, ``'KEEP_LAST'``) or an enum member.

    Returns
    -------
    int
        The rmw integer value.

    Raises
    ------
    ValueError
        If the value is not one of the policy's values.

    """
    value = getattr(value, 'value', value)
    if isinstance(value, bool):
        raise ValueError(f'QoS {name} must be an integer or a name, got {value!r}')
    if isinstance(value, int):
        if value not in table.values():
            raise ValueError(f'QoS {name} {value} is not one of {sorted(table.values())}')
        return value
    if isinstance(value, str):
        key = value.strip().lower()
        if key in table:
            return table[key]
    raise ValueError(f'QoS {name} {value!r} is not one of {sorted(table)}')


def _duration(name: str, value: Any) -> tuple[int, int]:
    """
    Return a duration as ``(sec, nsec)``.

    Parameters
    ----------
    name
        Field name, for the error message.
    value
        ``None`` (infinite), nanoseconds as int, ``(sec, nsec)`` or a mapping with ``sec`` and
        ``nsec``.

    Returns
    -------
    tuple[int, int]
        Seconds and nanoseconds.

    Raises
    ------
    ValueError
        If the value cannot be read as a duration.

    """
    if value is None:
        return INFINITE
    if isinstance(value, Mapping):
        return int(value['sec']), int(value['nsec'])
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 0:
            raise ValueError(f'QoS {name} must not be negative, got {value}')
        return divmod(value, 1_000_000_000)
    if isinstance(value, (tuple, list)) and len(value) == 2:
        return int(value[0]), int(value[1])
    raise ValueError(f'QoS {name} must be None, ns, (sec, nsec) or a mapping, got {value!r}')


@dataclass(frozen=True)
class QosProfileData:
    """
    One offered QoS profile, with the rmw integer enums rosbag2 version 8 stores.

    The defaults are what ``ros2 bag record`` typically sees from a reliable, volatile
    publisher: history and depth are not part of DDS discovery, so they read ``unknown``/0.
    """

    history: int = HISTORY['unknown']
    depth: int = 0
    reliability: int = RELIABILITY['reliable']
    durability: int = DURABILITY['volatile']
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: int = LIVELINESS['automatic']
    liveliness_lease_duration: tuple[int, int] = INFINITE
    avoid_ros_namespace_conventions: bool = False

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> QosProfileData:
        """
        Build a profile from a mapping such as one entry of ``offered_qos_profiles``.

        Parameters
        ----------
        data
            Keys as in rosbag2 metadata; enums as integers or names, durations as ``None``,
            ns, ``(sec, nsec)`` or ``{'sec': .., 'nsec': ..}``. Missing keys take the defaults.

        Returns
        -------
        QosProfileData
            The profile.

        Raises
        ------
        ValueError
            If a key is unknown or a value is invalid.

        """
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f'unknown QoS keys {sorted(unknown)}; known: {sorted(known)}')
        base = cls()
        return cls(
            history=_enum(HISTORY, 'history', data.get('history', base.history)),
            depth=int(data.get('depth', base.depth)),
            reliability=_enum(
                RELIABILITY, 'reliability', data.get('reliability', base.reliability)),
            durability=_enum(DURABILITY, 'durability', data.get('durability', base.durability)),
            deadline=_duration('deadline', data.get('deadline', base.deadline)),
            lifespan=_duration('lifespan', data.get('lifespan', base.lifespan)),
            liveliness=_enum(LIVELINESS, 'liveliness', data.get('liveliness', base.liveliness)),
            liveliness_lease_duration=_duration(
                'liveliness_lease_duration',
                data.get('liveliness_lease_duration', base.liveliness_lease_duration)),
            avoid_ros_namespace_conventions=bool(
                data.get('avoid_ros_namespace_conventions', False)),
        )

    @classmethod
    def reliable_volatile(cls, depth: int = 0) -> QosProfileData:
        """
        Return a reliable, volatile profile (the usual publisher).

        Parameters
        ----------
        depth
            History depth to record.

        Returns
        -------
        QosProfileData
            The profile.

        """
        return cls(depth=depth)

    @classmethod
    def latched(cls, depth: int = 1) -> QosProfileData:
        """
        Return a reliable, transient-local profile (a latched topic such as trajectory info).

        Parameters
        ----------
        depth
            History depth to record.

        Returns
        -------
        QosProfileData
            The profile.

        """
        return cls(history=HISTORY['keep_last'], depth=depth,
                   durability=DURABILITY['transient_local'])

    def to_dict(self) -> dict[str, Any]:
        """
        Return the profile as a version 8 metadata mapping.

        Returns
        -------
        dict[str, Any]
            Keys in rosbag2 order, integer enums, durations as ``{'sec', 'nsec'}``.

        """
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': {'sec': self.deadline[0], 'nsec': self.deadline[1]},
            'lifespan': {'sec': self.lifespan[0], 'nsec': self.lifespan[1]},
            'liveliness': self.liveliness,
            'liveliness_lease_duration': {
                'sec': self.liveliness_lease_duration[0],
                'nsec': self.liveliness_lease_duration[1],
            },
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }


def as_profiles(qos: QosLike | Iterable[QosLike] | None) -> list[QosProfileData]:
    """
    Normalise one profile, a sequence of profiles or ``None`` to a list of profiles.

    Parameters
    ----------
    qos
        A :class:`QosProfileData`, a mapping, a sequence of either, or ``None`` for the default
        reliable, volatile profile.

    Returns
    -------
    list[QosProfileData]
        The profiles.

    """
    if qos is None:
        return [QosProfileData()]
    if isinstance(qos, (QosProfileData, Mapping)):
        qos = [qos]
    return [q if isinstance(q, QosProfileData) else QosProfileData.from_mapping(q) for q in qos]


#: The 1 kHz streams in lockstep: reliable, deep enough that a subscriber lagging up to 10 s
#: behind (the recorder on a loaded machine) loses nothing, and transient-local so that a
#: subscriber whose match completes after the first message (discovery races at start-up) still
#: receives it: in lockstep a single lost message would stall the graph.
STREAM = QosProfileData(history=HISTORY['keep_last'], depth=10000,
                        reliability=RELIABILITY['reliable'],
                        durability=DURABILITY['transient_local'])
#: Latched values (the trajectory's fundamental): late joiners get the last one.
LATCHED = QosProfileData.latched()
#: The 1 kHz streams in realtime mode, publishers and subscriptions: best effort and volatile,
#: as sensor data are (rclpy's ``qos_profile_sensor_data``). A late state is useless to the loop,
#: so nothing is re-sent or acknowledged (measured: -0.25 cores for the graph, see
#: docs/performance.md), and a node (re)started during a run gets no burst of old messages.
REALTIME_STREAM = QosProfileData(history=HISTORY['keep_last'], depth=100,
                                 reliability=RELIABILITY['best_effort'],
                                 durability=DURABILITY['volatile'])
#: A stream read by sampling (the latest message only, taken by a timer): best effort, depth 1;
#: it matches both the lockstep and the realtime publishers.
SAMPLED = QosProfileData(history=HISTORY['keep_last'], depth=1,
                         reliability=RELIABILITY['best_effort'],
                         durability=DURABILITY['volatile'])
#: The controller's designs (``controller/design``): every one reaches the recorder, and a late
#: joiner gets the current one first.
DESIGNS = QosProfileData(history=HISTORY['keep_last'], depth=100,
                         reliability=RELIABILITY['reliable'],
                         durability=DURABILITY['transient_local'])
#: /diagnostics, as diagnostic_updater publishes it.
DIAGNOSTICS = QosProfileData(history=HISTORY['keep_last'], depth=10,
                             reliability=RELIABILITY['reliable'],
                             durability=DURABILITY['volatile'])


#: How the controller's (and ik's) joint-state input may be subscribed (``input_qos``).
INPUT_QOS = ('graph', 'driver')
#: The joint states of a robot driver (``input_qos: driver``): best effort and volatile, keep
#: last 10. Best effort requests match both reliable and best-effort offers and volatile ones
#: match volatile and transient-local offers, so the subscription receives from any ordinary
#: publisher: joint_state_broadcaster, ``ros2 topic pub`` (reliable, volatile), a sensor-data
#: driver (best effort).
DRIVER_INPUT = QosProfileData(history=HISTORY['keep_last'], depth=10,
                              reliability=RELIABILITY['best_effort'],
                              durability=DURABILITY['volatile'])
#: The commands to a robot driver (``input_qos: driver``; the Float64MultiArray output always):
#: what rclcpp's default ``SystemDefaultsQoS`` subscription of forward_command_controller and
#: a ``ros2 topic echo`` request, reliable and volatile, keep last 10. A reliable offer also
#: matches best-effort subscriptions.
DRIVER_OUTPUT = QosProfileData(history=HISTORY['keep_last'], depth=10,
                               reliability=RELIABILITY['reliable'],
                               durability=DURABILITY['volatile'])


def input_profile(mode: str, input_qos: str) -> QosProfileData:
    """
    Return the profile of a node's joint-state subscription.

    Parameters
    ----------
    mode
        ``'lockstep'`` or ``'realtime'``.
    input_qos
        ``'graph'`` (the stream profile of ``mode``, :func:`stream_profile`) or ``'driver'``
        (:data:`DRIVER_INPUT`, which matches every volatile publisher).

    Returns
    -------
    QosProfileData
        The subscription's profile.

    Raises
    ------
    ValueError
        If ``input_qos`` is not one of :data:`INPUT_QOS`.

    """
    if input_qos == 'graph':
        return stream_profile(mode)
    if input_qos == 'driver':
        return DRIVER_INPUT
    raise ValueError(f'input_qos {input_qos!r} is not one of {", ".join(INPUT_QOS)}')


def command_profile(mode: str, input_qos: str) -> QosProfileData:
    """
    Return the profile of the controller's JointState command publisher (``motor_commands``).

    Parameters
    ----------
    mode
        ``'lockstep'`` or ``'realtime'``.
    input_qos
        ``'graph'`` (the stream profile of ``mode``, what motor_sim subscribes with) or
        ``'driver'`` (:data:`DRIVER_OUTPUT`, which a default subscription matches).

    Returns
    -------
    QosProfileData
        The publisher's profile.

    Raises
    ------
    ValueError
        If ``input_qos`` is not one of :data:`INPUT_QOS`.

    """
    if input_qos == 'graph':
        return stream_profile(mode)
    if input_qos == 'driver':
        return DRIVER_OUTPUT
    raise ValueError(f'input_qos {input_qos!r} is not one of {", ".join(INPUT_QOS)}')


def stream_profile(mode: str) -> QosProfileData:
    """
    Return the profile of the 1 kHz streams (publishers and subscriptions) in ``mode``.

    Parameters
    ----------
    mode
        ``'lockstep'`` or ``'realtime'``.

    Returns
    -------
    QosProfileData
        :data:`STREAM` in lockstep, else :data:`REALTIME_STREAM`.

    """
    return STREAM if mode == 'lockstep' else REALTIME_STREAM


def is_reliable(profile: QosProfileData) -> bool:
    """
    Return whether a profile is reliable: the one reliability test of recorder and replay.

    Discovery reports the policy a publisher resolved to (reliable or best effort); anything
    else (``system_default``, ``unknown``, ``best_available`` in a foreign bag) counts as not
    reliable, which is the safe side for a subscription.

    Parameters
    ----------
    profile
        An offered or recorded profile.

    Returns
    -------
    bool
        True for ``reliable`` only.

    """
    return profile.reliability == RELIABILITY['reliable']


def is_transient_local(profile: QosProfileData) -> bool:
    """
    Return whether a profile is transient local (a latched topic).

    Parameters
    ----------
    profile
        An offered or recorded profile.

    Returns
    -------
    bool
        True for ``transient_local`` only.

    """
    return profile.durability == DURABILITY['transient_local']


def _policies(reliable: bool, transient_local: bool, depth: int) -> QosProfileData:
    return QosProfileData(
        history=HISTORY['keep_last'], depth=depth,
        reliability=RELIABILITY['reliable' if reliable else 'best_effort'],
        durability=DURABILITY['transient_local' if transient_local else 'volatile'])


def recording_subscription(offers: Iterable[QosProfileData], depth: int) -> QosProfileData:
    """
    Return the recorder's subscription of a topic: it matches every offer (as rosbag2's).

    A reliable request does not match a best-effort offer, nor a transient-local one a
    volatile offer: the subscription is reliable only if every publisher is, and transient
    local only if every publisher is (latched topics: it then receives their history).

    Parameters
    ----------
    offers
        The profiles the topic's publishers offer (none: reliable, volatile).
    depth
        The subscription's history depth (keep last).

    Returns
    -------
    QosProfileData
        Keep last ``depth``, reliable or best effort, transient local or volatile.

    """
    offers = list(offers)
    return _policies(all(is_reliable(p) for p in offers),
                     bool(offers) and all(is_transient_local(p) for p in offers), depth)


def replay_offer(recorded: Iterable[QosProfileData], default_depth: int) -> QosProfileData:
    """
    Return the publisher profile that re-offers a recorded topic (as ``ros2 bag play``).

    Where every recorded publisher agreed on a policy it is re-offered; where they disagreed,
    rosbag2's default is offered: reliable (which also matches best-effort subscribers) and
    volatile. So the replay is reliable if any recorded publisher was, and transient local only
    if every one was.

    Parameters
    ----------
    recorded
        The offered profiles stored for the topic (one per recorded publisher).
    default_depth
        History depth where no profile records one (discovery reports depth 0).

    Returns
    -------
    QosProfileData
        Keep last (the largest recorded depth, else ``default_depth``), reliable or best
        effort, transient local or volatile; for no profile reliable and volatile.

    """
    recorded = list(recorded)
    depth = max((p.depth for p in recorded), default=0) or default_depth
    return _policies(not recorded or any(is_reliable(p) for p in recorded),
                     bool(recorded) and all(is_transient_local(p) for p in recorded), depth)


def compatible(subscription: QosProfileData, offer: QosProfileData) -> bool:
    """
    Return whether a subscription matches a publisher's offer (reliability and durability).

    Parameters
    ----------
    subscription
        The requested profile.
    offer
        The publisher's offered profile.

    Returns
    -------
    bool
        False when the subscription requests more than the publisher offers: reliable from a
        publisher that is not, or transient local from one that is not.

    """
    if is_reliable(subscription) and not is_reliable(offer):
        return False
    return not (is_transient_local(subscription) and not is_transient_local(offer))


def _value(item: Any) -> Any:
    """Return ``item.value`` for an enum member, else ``item``."""
    return getattr(item, 'value', item)


def _nanoseconds(duration: Any) -> int:
    """Return a duration (rclpy ``Duration``, ns or ``(sec, nsec)``) as integer ns."""
    if hasattr(duration, 'nanoseconds'):
        return int(duration.nanoseconds)
    if isinstance(duration, (tuple, list)):
        return int(duration[0]) * 1_000_000_000 + int(duration[1])
    return int(duration)


def offered_profile(qos: Any) -> QosProfileData:
    """
    Convert an offered QoS profile (rclpy ``QoSProfile`` or alike) to :class:`QosProfileData`.

    Parameters
    ----------
    qos
        An object with ``history``, ``depth``, ``reliability``, ``durability``, ``deadline``,
        ``lifespan``, ``liveliness``, ``liveliness_lease_duration`` and
        ``avoid_ros_namespace_conventions`` (enums as members or integers, durations as
        rclpy ``Duration`` or ns), or a :class:`QosProfileData` (returned as it is).

    Returns
    -------
    QosProfileData
        The profile with rmw integer enums, as rosbag2 stores it.

    """
    if isinstance(qos, QosProfileData):
        return qos
    return QosProfileData.from_mapping({
        'history': int(_value(qos.history)),
        'depth': int(qos.depth),
        'reliability': int(_value(qos.reliability)),
        'durability': int(_value(qos.durability)),
        'deadline': _nanoseconds(qos.deadline),
        'lifespan': _nanoseconds(qos.lifespan),
        'liveliness': int(_value(qos.liveliness)),
        'liveliness_lease_duration': _nanoseconds(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    })


def dump_profiles(profiles: Iterable[QosProfileData]) -> str:
    """
    Serialise profiles to the version 8 ``offered_qos_profiles`` YAML string.

    The layout matches rosbag2's (a block sequence of mappings, no trailing newline); the same
    string goes into ``metadata.yaml`` and into the MCAP channel metadata.

    Parameters
    ----------
    profiles
        The profiles.

    Returns
    -------
    str
        The YAML text; empty for no profiles.

    """
    lines: list[str] = []
    for profile in profiles:
        first = True
        for key, value in profile.to_dict().items():
            lead = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.extend(f'    {k}: {v}' for k, v in value.items())
            elif isinstance(value, bool):
                lines.append(f'{lead}{key}: {"true" if value else "false"}')
            else:
                lines.append(f'{lead}{key}: {value}')
    return '\n'.join(lines)


def parse_profiles(text: str | list | None) -> list[QosProfileData]:
    """
    Parse ``offered_qos_profiles`` from version 8 (YAML string) or version 9 (list) metadata.

    Parameters
    ----------
    text
        The stored value.

    Returns
    -------
    list[QosProfileData]
        The profiles; empty for an empty value.

    Raises
    ------
    ValueError
        If the text is not a list of QoS mappings.

    """
    if not text:
        return []
    items = load_yaml(text) if isinstance(text, str) else text
    if not isinstance(items, list):
        raise ValueError(f'offered_qos_profiles is not a list: {text!r}')
    return [QosProfileData.from_mapping(item) for item in items]


class _YamlDumper(yaml.SafeDumper):
    """Block-style dumper: lists indented under their key, multi-line strings double-quoted."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        return super().increase_indent(flow, False)


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    style = '"' if '\n' in value else None
    return dumper.represent_scalar('tag:yaml.org,2002:str', value, style=style)


def _represent_none(dumper: yaml.SafeDumper, value: None) -> yaml.ScalarNode:
    return dumper.represent_scalar('tag:yaml.org,2002:null', '~')


_YamlDumper.add_representer(str, _represent_str)
_YamlDumper.add_representer(type(None), _represent_none)


def dump_yaml(data: Any) -> str:
    """
    Dump data as block YAML in insertion order, laid out like rosbag2's ``metadata.yaml``.

    Parameters
    ----------
    data
        Plain data (dicts, lists, str, int, bool, None).

    Returns
    -------
    str
        The YAML text.

    """
    return yaml.dump(data, Dumper=_YamlDumper, sort_keys=False, default_flow_style=False,
                     width=1 << 16, allow_unicode=True)


def load_yaml(text: str) -> Any:
    """
    Parse YAML text safely.

    Parameters
    ----------
    text
        The YAML.

    Returns
    -------
    Any
        The data.

    Raises
    ------
    ValueError
        If the text is not valid YAML.

    """
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f'invalid YAML: {err}') from None
