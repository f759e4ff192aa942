"""``resonant_ctrl.ament_index``: what it writes into a prefix, again, and what it removes."""

import os
from pathlib import Path
import sys

import pytest
from resonant_ctrl import ament_index
from support import ROOT

SCRIPTS = {'trajectory': 'resonant_ctrl.nodes.trajectory:main',
           'resonant-ctrl': 'resonant_ctrl.cli.main:main'}


def _tree(prefix: Path) -> dict[str, str]:
    """Return every file under ``prefix``, relative path to its text."""
    return {str(p.relative_to(prefix)): p.read_text() for p in sorted(prefix.rglob('*'))
            if p.is_file()}


def test_register_writes_the_layout_of_a_colcon_install(tmp_path):
    written = ament_index.register(tmp_path, ROOT, SCRIPTS, interpreter='/opt/py/bin/python')
    marker = tmp_path / 'share/ament_index/resource_index/packages/resonant_ctrl'
    assert written[0] == marker and marker.is_file()
    share = tmp_path / 'share' / 'resonant_ctrl'
    for name in ('package.xml', 'config/tracking.yaml', 'launch/tracking.launch.py'):
        assert (share / name).read_bytes() == (ROOT / name).read_bytes(), name
    lib = tmp_path / 'lib' / 'resonant_ctrl'
    assert sorted(p.name for p in lib.iterdir()) == ['resonant-ctrl', 'trajectory']
    text = (lib / 'trajectory').read_text()
    assert text.startswith('#!/opt/py/bin/python\n')
    assert 'from resonant_ctrl.nodes.trajectory import main' in text
    assert os.access(lib / 'trajectory', os.X_OK)
    # The script is valid Python that calls the entry point.
    compile(text, 'trajectory', 'exec')


def test_the_default_scripts_are_the_installed_console_scripts():
    scripts = ament_index.console_scripts()
    assert {'trajectory', 'ik', 'controller', 'motor_sim', 'mcap_logger',
            'resonant-ctrl'} <= set(scripts)
    assert scripts['controller'] == 'resonant_ctrl.nodes.controller:main'


def test_register_again_gives_the_same_files_and_drops_stale_ones(tmp_path):
    ament_index.register(tmp_path, ROOT, SCRIPTS)
    first = _tree(tmp_path)
    stale = tmp_path / 'lib' / 'resonant_ctrl' / 'removed_node'
    stale.write_text('#!/bin/sh\n')
    ament_index.register(tmp_path, ROOT, SCRIPTS)
    assert _tree(tmp_path) == first
    assert not stale.exists()


def test_unregister_removes_only_the_package(tmp_path):
    other = tmp_path / 'share/ament_index/resource_index/packages/rclpy'
    other.parent.mkdir(parents=True)
    other.write_text('')
    ament_index.register(tmp_path, ROOT, SCRIPTS)
    removed = ament_index.unregister(tmp_path)
    assert len(removed) == 3
    assert _tree(tmp_path) == {'share/ament_index/resource_index/packages/rclpy': ''}
    assert not (tmp_path / 'lib' / 'resonant_ctrl').exists()
    assert ament_index.unregister(tmp_path) == []


def test_a_folder_without_package_xml_is_refused(tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match='no package.xml'):
        ament_index.register(tmp_path / 'prefix', tmp_path, SCRIPTS)
    assert not (tmp_path / 'prefix').exists()
    code = ament_index.main(['register', '--prefix', str(tmp_path / 'p'), '--source',
                             str(tmp_path)])
    assert code == 1
    assert 'has no package.xml' in capsys.readouterr().err


def test_main_registers_into_the_prefix_given(tmp_path, capsys):
    assert ament_index.main(['register', '--prefix', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert ('executables for ros2 run: container controller ik live_view mcap_logger motor_sim '
            'resonant-ctrl') in out
    script = (tmp_path / 'lib' / 'resonant_ctrl' / 'ik').read_text()
    assert script.startswith(f'#!{sys.executable}\n')
    assert ament_index.main(['unregister', '--prefix', str(tmp_path)]) == 0
    assert 'removed 3 entries' in capsys.readouterr().out
