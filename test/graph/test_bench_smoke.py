"""
The benchmarks cannot break silently: ``bench/smoke.py`` (``make bench-smoke``) must pass.

The smoke run starts every benchmark with tiny counts (real ROS graphs, in a domain it leases
itself) and checks what each writes against ``bench/schema.py``; the checker itself is tested
here on hand-made results folders.
"""

import json
import subprocess
import sys

import pytest
from support import ROOT

BENCH = str(ROOT / 'bench')

sys.path.insert(0, BENCH)  # bench/ is not a package: its scripts import each other by name
try:
    import schema  # noqa: E402
    import smoke  # noqa: E402
finally:
    sys.path.remove(BENCH)


def _figure(name):
    return {'name': name, 'value': 1.0, 'unit': 'x', 'floor': None, 'ratio': None,
            'target': None, 'target_on': 'value', 'comparison': '<=', 'met': None, 'note': ''}


def _write(folder, name, figures, details):
    (folder / 'details').mkdir(parents=True, exist_ok=True)
    (folder / f'{name}.json').write_text(json.dumps(figures))
    (folder / 'details' / f'{name}.json').write_text(json.dumps(details))


CONTEXT = {'benchmark': 'demo', 'finished': 'now', 'machine': {}}


def test_check_accepts_what_is_listed(tmp_path):
    output = schema.Output(figures=('real-time factor, * loops', 'bag size'),
                           details=('graph/rtf', 'runs/*/held', 'lockstep_*/default/rtf'))
    _write(tmp_path, 'demo', [_figure('real-time factor, 3 loops'), _figure('bag size')],
           dict(CONTEXT, graph={'rtf': 2.0}, runs={'a': {'held': None}, 'b': {'held': 1}},
                lockstep_x={'default': {'rtf': 1.0}}))
    assert schema.check('demo', tmp_path, output) == []


def test_check_names_what_is_missing(tmp_path):
    output = schema.Output(figures=('bag size', 'wall time'),
                           details=('graph/rtf', 'runs/*/held', 'lockstep_*/default/rtf'))
    broken = _figure('wall time')
    del broken['met']
    _write(tmp_path, 'demo', [_figure('bag size'), broken],
           {'benchmark': 'demo', 'machine': {}, 'graph': {}, 'runs': {'a': {'held': 1}, 'b': {}}})
    problems = schema.check('demo', tmp_path, output)
    assert problems == [
        "demo.json: figure 'wall time' lacks met",
        'details/demo.json: no key finished',
        'details/demo.json: no key graph/rtf',
        'details/demo.json: no key runs/b/held',
        'details/demo.json: no key lockstep_* (none)',
    ], problems


def test_check_reports_files_not_written(tmp_path):
    problems = schema.check('lockstep', tmp_path)
    assert problems == ['lockstep.json was not written',
                        'details/lockstep.json was not written'], problems


def test_every_benchmark_has_a_step_and_keys():
    assert smoke.uncovered() == []


@pytest.mark.graph
def test_bench_smoke():
    """Every benchmark runs with tiny counts and writes the keys bench/schema.py lists."""
    result = subprocess.run([sys.executable, str(ROOT / 'bench' / 'smoke.py')], cwd=ROOT,
                            capture_output=True, text=True, stdin=subprocess.DEVNULL,
                            timeout=1800)
    assert result.returncode == 0, (f'bench/smoke.py failed (exit {result.returncode}):\n'
                                    f'{result.stdout}\n{result.stderr}')
