"""
The syntax of a configuration: ROS 2 params files, their sections, and ``-p`` assignments.

A params file maps node sections to ``ros__parameters``. A section names one node (``controller``,
``/controller``, ``/arm1/controller``, ``/**/controller``: any namespace) or every node
(``/**``). :func:`check_sections` checks that every section and key is known and every value
valid against its :class:`~resonant_ctrl.params.ParamSpec`; :func:`parse_overrides` is the one
reader of ``-p NODE:NAME:=VALUE``. Every problem raises :class:`ConfigError` with one message
naming the file (or ``-p``), the section, the key, the value and what is allowed. A renamed
parameter (:data:`~resonant_ctrl.params.DEPRECATED_NAMES`) is read under its new name, with a
warning on stderr (:func:`rename_deprecated`). The run as a whole is
:mod:`resonant_ctrl.config.run`. No rclpy here.
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path
import re
import sys
from typing import Any, Sequence

from resonant_ctrl.params import (
    defaults, DEPRECATED_NAMES, NODE_PARAMETERS, ParamSpec, spec_table)
import yaml

#: Parameters every rclpy node has besides its own.
BUILTIN_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})
#: Params-file sections that apply to every node.
WILDCARD_SECTIONS = ('/**', '**')


class ConfigError(ValueError):
    """A configuration problem; the message names the source, the key, the value, the rule."""


class RosYamlLoader(yaml.SafeLoader):
    """
    YAML with the scalars read as rcl reads a parameter value (params files and ``-p``).

    rcl's parser takes a plain scalar that ``strtod`` reads whole as a double, so ``5e-2``,
    ``1e3`` and ``1E-3`` are numbers to ROS; YAML 1.1 (PyYAML) wants a dot and a signed exponent
    (``5.0e-2``) and reads them as text. Quoted scalars stay text, as in rcl.
    """


RosYamlLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def load_yaml(text: str) -> Any:
    """Return a YAML document read as rcl reads parameters (:class:`RosYamlLoader`)."""
    return yaml.load(text, Loader=RosYamlLoader)  # noqa: S506 (a SafeLoader)


# -- params files -----------------------------------------------------------------------------


def default_config() -> Path:
    """Return config/tracking.yaml from the source tree, or the installed share directory."""
    source = Path(__file__).resolve().parents[2] / 'config' / 'tracking.yaml'
    if source.is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('resonant_ctrl')) / 'config' / 'tracking.yaml'
    except (ImportError, LookupError, OSError):  # no ament index (AMENT_PREFIX_PATH unset)
        return source


def _check_lists(tree: Any, source: str, section: str, name: str = '') -> None:
    """Raise if a list mixes types: rcl refuses such a file (one type per sequence)."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            _check_lists(value, source, section, f'{name}.{key}' if name else str(key))
    elif isinstance(tree, list) and tree:
        kinds = {type(item).__name__ for item in tree}
        if len(kinds) > 1:
            hint = (' (write 0.0, not 0, in a list of numbers)'
                    if kinds == {'int', 'float'} else '')
            raise ConfigError(
                f'{source}: {section}: {name} = {tree!r} mixes '
                f'{" and ".join(sorted(kinds))} values; a ROS parameter list holds one '
                f'type{hint}')


def _yaml_problem(error: yaml.YAMLError) -> str:
    """Return a YAML error in one line: where, what, and in which construct."""
    mark = getattr(error, 'problem_mark', None)
    problem = getattr(error, 'problem', None)
    if mark is None or problem is None:
        return ' '.join(str(error).split())
    context = getattr(error, 'context', None)
    return (f'line {mark.line + 1}, column {mark.column + 1}: {problem}'
            + (f' ({context})' if context else ''))


def load_params_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """
    Read a ROS 2 params file.

    Raises
    ------
    ConfigError
        If the file is missing, not YAML, not a mapping of node names to ``ros__parameters``,
        or has a list that mixes types (which rcl refuses).

    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ConfigError(f'cannot read params file {path}: {error.strerror or error}') from None
    except UnicodeDecodeError:
        raise ConfigError(f'params file {path} is not a text file') from None
    return parse_params(text, f'params file {path}')


def parse_params(text: str, source: str) -> dict[str, Any]:
    """
    Parse the text of a ROS 2 params file (:func:`load_params_file` without the reading).

    Parameters
    ----------
    text
        The YAML.
    source
        How messages name it, e.g. ``'params file config/tracking.yaml'``.

    Raises
    ------
    ConfigError
        As :func:`load_params_file`.

    """
    try:
        data = load_yaml(text) or {}
    except yaml.YAMLError as error:
        raise ConfigError(f'{source} is not valid YAML: {_yaml_problem(error)}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'{source} must map node names to ros__parameters')
    for node, section in data.items():
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ConfigError(f'{source}: entry {node!r} must contain a ros__parameters mapping')
        if not isinstance(section['ros__parameters'] or {}, dict):
            raise ConfigError(f'{source}: {node}: ros__parameters must be a mapping')
        _check_lists(section['ros__parameters'] or {}, source, str(node))
        section['ros__parameters'] = rename_deprecated(section['ros__parameters'] or {},
                                                       f'{source}: {node}')
    return data


#: The renamed parameters already reported, by (source, old name): one warning each.
_REPORTED: set[tuple[str, str]] = set()


def deprecated_name(name: str, source: str) -> str:
    """Return the current name of parameter ``name`` (warning once if it was renamed)."""
    new = DEPRECATED_NAMES.get(name)
    if new is None:
        return name
    if (source, name) not in _REPORTED:
        _REPORTED.add((source, name))
        print(f'warning: {source}: deprecated parameter {name}: read as {new}; rename it',
              file=sys.stderr)
    return new


def rename_deprecated(tree: dict[str, Any], source: str) -> dict[str, Any]:
    """
    Return a ``ros__parameters`` tree with the renamed parameters under their new names.

    The tree is returned as it is when it has none; else rebuilt, nested as a hand-written file.

    Raises
    ------
    ConfigError
        If both the old and the new name are set.

    """
    flat = flatten(tree)
    if not any(name in DEPRECATED_NAMES for name in flat):
        return tree
    renamed: dict[str, Any] = {}
    for name, value in flat.items():
        new = DEPRECATED_NAMES.get(name)
        if new is not None and new in flat:
            raise ConfigError(f'{source}: {name} and {new} are both set; {name} is the old name '
                              f'of {new}: keep only {new}')
        _set_nested(renamed, deprecated_name(name, source), value)
    return renamed


def flatten(tree: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    """Return a nested parameter mapping with dotted names (``joint1: {K: 1}`` -> ``joint1.K``)."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def section_node(section: str) -> str | None:
    """
    Return the node a params-file section is for, or None for a section of every node.

    ``controller``, ``/controller``, ``/arm1/controller`` and ``/**/controller`` are all for
    ``controller`` (in its namespace, in ``arm1``, in any namespace); ``/**`` is for every node.
    """
    name = str(section).rstrip('/').rsplit('/', 1)[-1]
    return None if str(section) in WILDCARD_SECTIONS or name in ('', '*', '**') else name


def section_applies(section: str, node: str, namespace: str = '/',
                    relative: bool = False) -> bool:
    """
    Return whether ``section`` gives parameters to ``node`` in ``namespace``.

    As rcl reads a params file: ``/**`` applies to every node, ``/**/controller`` to the
    controller in any namespace, ``/arm1/controller`` in ``arm1``, and ``controller`` or
    ``/controller`` in the root namespace only. ``relative`` reads a user's file for a graph
    started under ``namespace`` (``resonant-ctrl run --namespace``): the root sections then
    mean the nodes of this graph.
    """
    key = str(section)
    if key in WILDCARD_SECTIONS:
        return True
    if section_node(key) != node:
        return False
    prefix = ('/' + key.lstrip('/')).rsplit('/', 1)[0]
    if prefix == '/**':
        return True
    if prefix == '':
        return relative or namespace.rstrip('/') == ''
    return prefix == '/' + namespace.strip('/')


def node_sections(data: dict[str, Any], node: str, namespace: str = '/',
                  relative: bool = False) -> list[str]:
    """
    Return the sections of ``data`` that apply to ``node`` (:func:`section_applies`).

    Lowest precedence first: ``/**``, then the node's own, each in file order.
    """
    keys = [key for key in data if section_applies(key, node, namespace, relative)]
    return sorted(keys, key=lambda key: section_node(key) is not None)


def node_parameters(data: dict[str, Any], node: str, namespace: str = '/',
                    relative: bool = True) -> dict[str, Any]:
    """
    Return the flat parameters a node gets from a params file (``/**`` then its own).

    ``relative`` (the default) reads the root sections as this graph's nodes
    (:func:`section_applies`).
    """
    values: dict[str, Any] = {}
    for key in node_sections(data, node, namespace, relative):
        values.update(flatten((data[key] or {}).get('ros__parameters') or {}))
    return values


def unknown_parameter(source: str, section: str, name: str, known: Sequence[str],
                      node: str) -> str:
    """Return the message for an unknown parameter, with the closest known name."""
    close = difflib.get_close_matches(name, list(known), n=1)
    hint = f'; did you mean {close[0]!r}?' if close else ''
    return (f'{source}: {section}: unknown parameter {name!r}{hint} (the parameters of '
            f'{node} are listed in docs/parameters.md)')


def check_value(spec: ParamSpec, value: Any, source: str, section: str) -> Any:
    """Return ``value`` validated by ``spec``, or raise :class:`ConfigError` naming the source."""
    try:
        return spec.validate(value)
    except ValueError as error:
        raise ConfigError(f'{source}: {section}: {error}') from None


def check_sections(data: dict[str, Any], source: str,
                   nodes: dict[str, list[ParamSpec]] | None = None,
                   validate: bool = True) -> None:
    """
    Check that every section and key is known and every value valid.

    Parameters
    ----------
    data
        Parsed params file (node name -> ``ros__parameters``).
    source
        How to name the origin in messages (``params file config/x.yaml``, ``-p``).
    nodes
        Node name -> specs (default: every node of the package).
    validate
        Also check every value against its spec (False: the sections and keys only, for a
        caller that validates each value where it uses it).

    Raises
    ------
    ConfigError
        For an unknown section or key, or an invalid value.

    """
    nodes = NODE_PARAMETERS if nodes is None else nodes
    tables = {node: spec_table(specs) for node, specs in nodes.items()}
    for section, content in data.items():
        flat = flatten((content or {}).get('ros__parameters') or {})
        if section in WILDCARD_SECTIONS:
            for name, value in flat.items():
                owners = [node for node, table in tables.items() if name in table]
                if not owners and name not in BUILTIN_PARAMETERS:
                    known = sorted(set().union(*tables.values()))
                    raise ConfigError(unknown_parameter(source, section, name, known, 'each node'))
                for node in owners if validate else ():
                    check_value(tables[node][name], value, source, f'{section} ({node})')
            continue
        node = section_node(section) or ''
        if node not in tables:
            close = difflib.get_close_matches(node, list(tables), n=1)
            hint = f'; did you mean {close[0]!r}?' if close else ''
            raise ConfigError(f'{source}: unknown node section {section!r}{hint} (the nodes: '
                              f'{", ".join(tables)}, or /** for all)')
        for name, value in flat.items():
            spec = tables[node].get(name)
            if spec is None:
                if name in BUILTIN_PARAMETERS or name.startswith('qos_overrides.'):
                    continue
                raise ConfigError(unknown_parameter(source, section, name, list(tables[node]),
                                                    node))
            if validate:
                check_value(spec, value, source, section)


def effective_values(data: dict[str, Any], node: str, namespace: str = '/') -> dict[str, Any]:
    """Return every parameter of ``node``: the defaults with the file's valid values on top."""
    specs = NODE_PARAMETERS[node]
    table = spec_table(specs)
    values = defaults(specs)
    for name, value in node_parameters(data, node, namespace).items():
        if name in table:
            values[name] = table[name].validate(value)
    return values


def set_parameter(data: dict[str, Any], node: str, name: str, value: Any) -> None:
    """Set a dotted parameter in ``node``'s section, nested as in a hand-written file."""
    tree = data.setdefault(node, {})
    if tree.get('ros__parameters') is None:
        tree['ros__parameters'] = {}
    _set_nested(tree['ros__parameters'], name, value)


def _set_nested(tree: dict[str, Any], name: str, value: Any) -> None:
    *groups, leaf = name.split('.')
    for group in groups:
        if not isinstance(tree.get(group), dict):
            tree.pop(group, None)
            tree[group] = {}
        tree = tree[group]
    tree[leaf] = value


def parse_assignment(assignment: str) -> tuple[str, str, Any]:
    """
    Return one ``-p`` assignment as ``(node, name, value)``; node ``'/**'`` for every node.

    Parameters
    ----------
    assignment
        ``NODE:NAME:=VALUE`` or ``NAME:=VALUE``; VALUE is YAML as rcl reads it (``0.03``,
        ``5e-2``, ``[0.2, 0.2, 0.2]``; :class:`RosYamlLoader`).

    Raises
    ------
    ConfigError
        For an assignment without ``:=`` or a name, or a value that is not YAML.

    """
    target, sep, text = assignment.partition(':=')
    node, _, name = target.rpartition(':')
    if not sep or not name:
        raise ConfigError(f'-p {assignment}: expected NODE:NAME:=VALUE or NAME:=VALUE')
    try:
        value = load_yaml(text)
    except yaml.YAMLError as error:
        raise ConfigError(f'-p {assignment}: the value is not valid YAML: '
                          f'{_yaml_problem(error)}') from None
    return node.lstrip('/') or '/**', deprecated_name(name, f'-p {assignment}'), value


def parse_overrides(assignments: Sequence[str]) -> dict[str, dict[str, Any]]:
    """
    Return ``-p`` assignments (:func:`parse_assignment`) as ``{node: {name: value}}``.

    Raises
    ------
    ConfigError
        As :func:`parse_assignment`.

    """
    overrides: dict[str, dict[str, Any]] = {}
    for assignment in assignments:
        node, name, value = parse_assignment(assignment)
        overrides.setdefault(node, {})[name] = value
    return overrides


def overrides_document(overrides: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Return ``{node: {name: value}}`` overrides as a params file's data."""
    return {node: {'ros__parameters': dict(values)} for node, values in overrides.items()}


def apply_overrides(data: dict[str, Any], overrides: dict[str, dict[str, Any]] | None,
                    source: str = '-p') -> None:
    """
    Check ``-p`` overrides (:func:`parse_overrides`) and set them in a params file's data.

    ``source`` names them in the error messages.

    Raises
    ------
    ConfigError
        For an unknown node or parameter, or a value out of its spec (the message names it).

    """
    if not overrides:
        return
    check_sections(overrides_document(overrides), source)
    for node, values in overrides.items():
        for name, value in values.items():
            set_parameter(data, node, name, value)
