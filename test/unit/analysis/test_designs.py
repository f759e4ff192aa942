"""The controller's designs read back from a recording (analysis.designs)."""

import json

import numpy as np
from resonant_ctrl.analysis.designs import re_designs, recorded_designs
from resonant_ctrl.analysis.table import RunData, TopicNames
from resonant_ctrl.bag.reader import Series


def _run(texts):
    names = TopicNames()
    series = Series(topic=names.design, type_name='std_msgs/msg/String',
                    log_ns=np.arange(len(texts), dtype=np.int64),
                    publish_ns=np.arange(len(texts), dtype=np.int64))
    series.values['data'] = np.asarray(texts, dtype=object)
    return RunData(path=None, names=names, series={names.design: series}, topics={})


def _design(after, omega0=1.3, lam=0.05, what='re-designed'):
    return json.dumps({'what': what, 'after_stamp_ns': after, 'omega0': omega0,
                       'values': {'joint1.lambda': lam}})


def test_designs_read_back_and_only_changes_while_the_path_ran_are_re_designs():
    run = _run([_design(None, what='initial design'), 'not json', _design(100),
                _design(200), _design(300, lam=0.02), _design(400, omega0=1.0)])
    designs = recorded_designs(run)
    assert [d.after_stamp_ns for d in designs] == [None, 100, 200, 300, 400]
    assert any('not a design' in w for w in run.warnings)
    changes = re_designs(designs, t0_ns=150)
    # 100 is before the path (the run's own design), 200 repeats it; 300 and 400 change it.
    assert [d.after_stamp_ns for d in changes] == [300, 400]
    assert changes[0].values == {'joint1.lambda': 0.02} and changes[1].omega0 == 1.0


def test_a_bag_without_designs_has_none():
    run = _run([])
    assert recorded_designs(run) == []
