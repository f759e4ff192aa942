"""The design study tables (``resonant-ctrl study NAME``): their figures, not their format."""

import json
import math

from resonant_ctrl.cli.main import main
from resonant_ctrl.controller import ANTI_WINDUP_MODES, METHODS
from resonant_ctrl.study.tables import (
    antiwindup_table, baselines_table, discretisation_table, realism_table, TABLES)

#: The lockstep graph's loop >= 2 figure of the paper's configuration [mm] (docs/design.md).
LOCKSTEP_LOOP2_MM = 0.0071367


def test_discretisation_tustin_prewarp_matches_the_controller_at_its_frequency():
    rows = {row['method']: row for row in discretisation_table().rows}
    assert set(rows) == set(METHODS)
    # Prewarping puts the resonance exactly at ω0: the best match near ω0 of the bilinear
    # methods, and the resonant poles at angle ω0 Ts.
    assert rows['tustin_prewarp']['error_near_w0'] < rows['tustin']['error_near_w0'] / 10
    assert math.isclose(rows['tustin_prewarp']['resonant_angle_per_ts'], math.sqrt(1.677),
                        rel_tol=1e-9)
    # The impulse-invariant controller is the one with a tighter sample-time limit.
    assert rows['impulse']['max_stable_ts_ms'] < rows['tustin_prewarp']['max_stable_ts_ms']
    assert all(0 < row['loop_radius'] < 1 for row in rows.values())


def test_antiwindup_schemes_cut_the_overshoot_of_a_saturated_step():
    rows = antiwindup_table().rows
    for step in (20.0, 100.0):
        of = {r['scheme']: r for r in rows if r['step_rad'] == step and r['limit_v'] == 12.0}
        assert set(of) == {'none', *ANTI_WINDUP_MODES}
        for scheme in set(ANTI_WINDUP_MODES) - {'none'}:
            assert of[scheme]['overshoot_pct'] < of['none']['overshoot_pct'] / 10
            assert of[scheme]['final_error_rad'] < 1e-9  # settles: no lasting windup
        assert of['none']['final_error_rad'] > 1.0  # without anti-windup it never recovers


def test_baselines_the_resonant_controller_tracks_far_better_than_pd_and_pid():
    rows = {row['controller']: row for row in baselines_table(smoke=True).rows}
    assert set(rows) == {'pd', 'pid', 'resonant'}
    assert math.isclose(rows['resonant']['error_loops2_mm'], LOCKSTEP_LOOP2_MM, rel_tol=1e-4)
    for kind in ('pd', 'pid'):
        assert rows[kind]['error_loops2_mm'] > 100 * rows['resonant']['error_loops2_mm']
    assert rows['resonant']['Ms'] < 1.6


def test_realism_an_ideal_sensor_changes_nothing_and_a_coarse_one_costs_accuracy():
    rows = realism_table(smoke=True).rows
    ideal = next(r for r in rows if r['encoder_counts_per_rev'] == 0 and r['noise_std_rad'] == 0)
    assert math.isclose(ideal['error_loops2_mm'], LOCKSTEP_LOOP2_MM, rel_tol=1e-4)
    assert ideal['chatter_rms_v'] == [0.0, 0.0, 0.0]
    coarse = next(r for r in rows if r['encoder_counts_per_rev'] == 1024)
    assert coarse['error_loops2_mm'] > ideal['error_loops2_mm']
    assert all(c > 0 for c in coarse['chatter_rms_v'])


def test_the_command_prints_the_table_and_writes_its_rows(tmp_path, capsys):
    out = tmp_path / 'antiwindup.json'
    assert main(['study', 'antiwindup', '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    table = TABLES['antiwindup'](False)
    assert printed.strip() == table.text().strip()
    assert json.loads(out.read_text())['rows'] == json.loads(json.dumps(list(table.rows)))
