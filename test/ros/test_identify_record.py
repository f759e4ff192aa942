"""
``identify`` on a realtime record: missing samples bridged, each command from its arrival.

A real MCAP bag written as the recorder writes one, of the paper's linear motors driven as a
realtime run drives them: command k is stamped with state k's instant and applied from its
arrival, 0.1-0.4 ms later (2 % of them after the next instant, 1 % never sent: the amplifier
holds the last one); 1 % of the states are missing (skipped or lost), and one 20-sample gap
breaks the record. The motor angles are the exact response to that timeline, quantised by a
65536 counts/rev encoder.
"""

import numpy as np
import pytest
from resonant_ctrl.analysis.experiment import MAX_BRIDGED, read_record
from resonant_ctrl.bag.writer import BagWriter
from resonant_ctrl.config import load_run_config
from resonant_ctrl.config.files import default_config
from resonant_ctrl.config.record import run_config_metadata, RUN_CONFIG_RECORD
from resonant_ctrl.identification import identify_joints, prbs
from resonant_ctrl.motor import PAPER_GEAR_RATIOS, PAPER_K, PAPER_T
from sensor_msgs.msg import JointState
from support.bags import cdr, stamp
import yaml

TS_NS = 1_000_000
SAMPLES = 8000
T0_NS = 1_700_000_000_000_000_000
COUNT = 2.0 * np.pi / 65536


def _motor_response(starts_ns, volts, until_ns, ratio):
    """Return the joint angles at the sample instants of the piecewise-constant voltage."""
    theta, omega = 0.0, 0.0
    out = np.empty(len(until_ns))
    j = 0
    t = int(starts_ns[0])
    for k, end in enumerate(until_ns):
        while t < end:
            nxt = min(end, starts_ns[j + 1] if j + 1 < len(starts_ns) else end)
            h = (nxt - t) * 1e-9
            w = PAPER_K * volts[j]
            decay = np.exp(-h / PAPER_T)
            theta += w * h + (omega - w) * PAPER_T * (1.0 - decay)
            omega = w + (omega - w) * decay
            t = nxt
            if j + 1 < len(starts_ns) and t >= starts_ns[j + 1]:
                j += 1
        out[k] = np.round(theta / COUNT) * COUNT / ratio
    return out


def _write(path, rng):
    _, u = prbs([2.0, 2.0, 2.0], hold=0.02, duration=SAMPLES * 1e-3).sample(1e-3)
    u = u[:SAMPLES] + 0.5 * np.sin(np.arange(SAMPLES)[:, None] * 2e-3 * np.pi)
    stamps = T0_NS + np.arange(SAMPLES, dtype=np.int64) * TS_NS
    delays = rng.integers(100_000, 400_000, SAMPLES)
    late = rng.random(SAMPLES) < 0.02
    delays[late] = rng.integers(1_200_000, 2_500_000, int(late.sum()))
    sent = rng.random(SAMPLES) >= 0.01
    sent[:2] = True
    arrivals = stamps + delays
    # What the amplifier applied: each sent command from its arrival, unless a newer one
    # was applied before it came.
    order = np.argsort(arrivals[sent], kind='stable')
    index = np.flatnonzero(sent)[order]
    newest = np.maximum.accumulate(index)
    applied = index[index >= newest]
    starts = np.maximum.accumulate(arrivals[applied])
    angles = np.column_stack([
        _motor_response(np.r_[stamps[0], starts], np.r_[0.0, u[applied, j]],
                        stamps + TS_NS, ratio) for j, ratio in enumerate(PAPER_GEAR_RATIOS)])
    # Angle k is measured at instant k (before command k acts): shift by one sample.
    angles = np.vstack([np.zeros(3), angles[:-1]])
    measured = rng.random(SAMPLES) >= 0.01
    measured[:2] = True
    measured[-2:] = True
    measured[3000:3020] = False                       # breaks the record: 3020.. is kept
    params = path.parent / 'params.yaml'
    document = load_run_config(default_config(), {'/**': {'mode': 'realtime'}}).document()
    params.write_text(yaml.safe_dump(document))
    writer = BagWriter(path)
    writer.add_metadata(RUN_CONFIG_RECORD, run_config_metadata(params, 'test'))
    for topic in ('/joint_states', '/motor_commands'):
        writer.add_topic(topic, 'sensor_msgs/msg/JointState')
    names = ['joint1', 'joint2', 'joint3']
    for k in range(SAMPLES):
        if measured[k]:
            writer.write('/joint_states', cdr(JointState(
                header=_header(stamps[k]), name=names, position=list(angles[k])), ('s',)),
                int(stamps[k]) + 50_000, int(stamps[k]) + 10_000)
        if sent[k]:
            # The recorder receives later than the simulator: only the send time is close.
            writer.write('/motor_commands', cdr(JointState(
                header=_header(stamps[k]), name=names, effort=list(u[k])), ('c',)),
                int(arrivals[k]) + 700_000, int(arrivals[k]))
    writer.close()
    return measured, sent


def _header(ns):
    from std_msgs.msg import Header
    return Header(stamp=stamp(int(ns)), frame_id='')


def test_a_realtime_record_is_bridged_and_identified_from_the_applied_voltages(tmp_path):
    bag = tmp_path / 'realtime'
    measured, sent = _write(bag, np.random.default_rng(7))
    record = read_record(bag)
    assert record.mode == 'realtime'
    assert len(record.time) == SAMPLES - 3020
    assert record.skipped == 3020
    assert record.bridged == int(np.count_nonzero(~measured[3020:]))
    assert record.held == int(np.count_nonzero(~sent[3020:]))
    assert 100e-6 <= record.delay_s <= 400e-6
    # The counts come from the measured states (an interpolated one would give a fraction).
    for resolution, ratio in zip(record.resolutions, PAPER_GEAR_RATIOS):
        counts = resolution / (COUNT / ratio)
        assert counts >= 1.0 - 1e-9 and counts == pytest.approx(round(counts), abs=1e-6)
    results = identify_joints(record.time, record.voltages, record.positions,
                              PAPER_GEAR_RATIOS, friction='none',
                              resolutions=list(record.resolutions))
    # Measured: K within 1e-5, T within 5e-4 (the mean voltage over a sample stands for the
    # switch inside it). From the states' instants instead, T came out 8 % long on a realtime
    # run of the graph.
    for result in results:
        assert result.value('K') == pytest.approx(PAPER_K, rel=1e-3), result.joint
        assert result.value('T') == pytest.approx(PAPER_T, rel=1e-2), result.joint
    assert MAX_BRIDGED < 20
