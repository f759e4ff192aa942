"""The simulator's status lines and what a run's output says about stale inputs."""

from resonant_ctrl.status import before_finished, format_finished, STALE_INPUT


def _line(node: str, level: str, text: str) -> str:
    return f'[{node:<11}] [{level}] {text}\n'


FINISHED = _line('motor_sim', 'INFO', format_finished(14533, 15.4, 'wall=15.4 s, rtf=1.000'))
STALL = _line('controller', 'ERROR', 'setpoints stale: no good message for 0.21 s: zero volts')
COMMANDS = _line('motor_sim', 'ERROR', 'no valid /arm1/motor_commands for 0.201 s: zero volts')


def test_a_stall_during_the_run_is_seen():
    output = STALL + COMMANDS + FINISHED
    assert len(STALE_INPUT.findall(before_finished(output))) == 2


def test_the_inputs_stopping_after_the_simulator_finished_are_the_graph_ending():
    output = _line('run', 'INFO', 'loop 3 of 3') + FINISHED + STALL
    assert STALE_INPUT.findall(output) and not STALE_INPUT.findall(before_finished(output))


def test_without_a_finished_line_the_whole_output_counts():
    assert before_finished(STALL) == STALL
