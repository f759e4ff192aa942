"""
A node's own command line, checked before rclpy reads it (``ros2 run``, ``ros2 launch``).

:func:`check_node_arguments` reads the params files and ``-p`` assignments inside
``--ros-args`` as rcl will and refuses a bad value with the message of
:mod:`resonant_ctrl.config.files`, so that a node never starts on a value it would refuse
later. No rclpy here.
"""

from __future__ import annotations

from pathlib import Path
import tempfile
from typing import Sequence

from resonant_ctrl.config.files import (
    BUILTIN_PARAMETERS, check_sections, check_value, ConfigError, flatten, load_params_file,
    load_yaml, node_sections, parse_assignment, unknown_parameter, WILDCARD_SECTIONS)
from resonant_ctrl.params import DEPRECATED_NAMES, ParamSpec, spec_table
import yaml

#: ``--ros-args`` flags that take a value.
_VALUE_FLAGS = frozenset({'-p', '--param', '-r', '--remap', '--params-file', '-e', '--enclave',
                          '--log-level', '--log-config-file', '--log-file-name'})


def parse_ros_arguments(argv: Sequence[str]) -> tuple[list[str], list[str], str | None, str]:
    """
    Return the params files, ``-p`` assignments, ``__node`` and ``__ns`` remaps of a command line.

    Only the parts inside ``--ros-args ... [--]`` count, as for rcl; the namespace is ``/``
    unless remapped.
    """
    files: list[str] = []
    params: list[str] = []
    name = None
    namespace = '/'
    inside = False
    items = list(argv)
    index = 0
    while index < len(items):
        item = items[index]
        index += 1
        if item == '--ros-args':
            inside = True
            continue
        if item == '--':
            inside = False
            continue
        if not inside or item not in _VALUE_FLAGS or index >= len(items):
            continue
        value = items[index]
        index += 1
        if item == '--params-file':
            files.append(value)
        elif item in ('-p', '--param'):
            params.append(value)
        elif item in ('-r', '--remap'):
            left, _, right = value.partition(':=')
            key = left.rsplit(':', 1)[-1]
            if key in ('__node', '__name'):
                name = right
            elif key == '__ns':
                namespace = '/' + right.strip('/')
    return files, params, name, namespace


def rename_deprecated_arguments(argv: Sequence[str]) -> list[str]:
    """
    Return a command line whose ``-p`` assignments and params files use the current names.

    ``-p ellipse.speed:=0.3`` becomes ``-p path.speed:=0.3`` (:data:`~resonant_ctrl.params.
    DEPRECATED_NAMES`, with the warning of :func:`~resonant_ctrl.config.files.deprecated_name`),
    and a params file with an old name is replaced by a renamed copy (in a temporary folder),
    so that rcl orders them as it would the new names. Call it once the arguments are checked
    (:func:`check_node_arguments`): the files are readable.
    """
    items = list(argv)
    inside = False
    for index, item in enumerate(items):
        flag = items[index - 1] if index > 0 else ''
        if item in ('--ros-args', '--'):
            inside = item == '--ros-args'
        elif inside and flag in ('-p', '--param') and ':=' in item:
            _, name, _ = parse_assignment(item)  # renamed
            target = item.partition(':=')[0]
            old = target.rpartition(':')[2]
            if old != name:
                items[index] = target[:len(target) - len(old)] + name + item[len(target):]
        elif inside and flag == '--params-file':
            items[index] = _renamed_file(item)
    return items


def _renamed_file(path: str) -> str:
    """Return ``path``, or a copy under the current names if it uses a renamed parameter."""
    raw = load_yaml(Path(path).read_text())
    if not isinstance(raw, dict) or not any(
            name in DEPRECATED_NAMES for section in raw.values() if isinstance(section, dict)
            for name in flatten(section.get('ros__parameters') or {})):
        return path
    copy = Path(tempfile.mkdtemp(prefix='resonant_ctrl_renamed_')) / Path(path).name
    copy.write_text(yaml.safe_dump(load_params_file(path), sort_keys=False))
    return str(copy)


def check_node_arguments(node: str, specs: Sequence[ParamSpec], argv: Sequence[str]) -> str:
    """
    Check a node's params files and ``-p`` overrides before rclpy reads them.

    The node's own section must hold only its parameters; every value it would get (own
    section, ``/**``, ``-p``) must be valid. Sections of other nodes are not checked here.

    Returns
    -------
    str
        The node name (after a ``__node:=`` remap).

    Raises
    ------
    ConfigError
        Naming the file or the ``-p`` argument, the key, the value and what is allowed.

    """
    files, params, remapped, namespace = parse_ros_arguments(argv)
    node = remapped or node
    table = spec_table(specs)
    for path in files:
        data = load_params_file(path)
        for section in node_sections(data, node, namespace):
            if section not in WILDCARD_SECTIONS:
                check_sections({section: data[section]}, f'params file {path}',
                               {node: list(specs)})
                continue
            flat = flatten((data[section] or {}).get('ros__parameters') or {})
            for name, value in flat.items():
                if name in table:
                    check_value(table[name], value, f'params file {path}', section)
    for assignment in params:
        owner, name, value = parse_assignment(assignment)
        if owner != '/**' and owner != node:
            continue
        spec = table.get(name)
        if spec is None:
            if name in BUILTIN_PARAMETERS or name.startswith('qos_overrides.'):
                continue
            raise ConfigError(unknown_parameter(f'-p {assignment}', node, name, list(table),
                                                node))
        check_value(spec, value, f'-p {assignment}', node)
    return node
