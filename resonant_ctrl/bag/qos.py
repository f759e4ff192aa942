"""
QoS profiles and metadata YAML as rosbag2 stores them, without rclpy.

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
