"""A scenario file without a block runs on the nodes as offline (core.config's defaults)."""


from core.test_defaults import MISSING, without, write
from pendulum3d_ros.core import config
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros.launch import run_closed_loop
import pytest


DURATION = 0.3


@pytest.mark.parametrize('block', sorted(MISSING))
def test_a_file_without_a_block_runs_the_same_offline_and_on_the_nodes(
        tmp_path, domain_id, block):
    path = write(tmp_path, without(MISSING[block]))
    offline = simulate(config.load_scenario(path, duration=DURATION)).summary
    full = simulate(config.load_scenario('tracking', duration=DURATION)).summary
    outcome = run_closed_loop(RunSpec(path, duration=DURATION, domain=domain_id, composed=True,
                                      logs=str(tmp_path / 'logs'),
                                      parameters={'torque_timeout': 120.0},
                                      viz=False), progress=False)
    assert outcome.exit_codes == {'composed': 0}
    assert outcome.messages == []
    compared = ('scenario', 'controller', 'dt', 'steps', 'final_attitude_error',
                'max_sliding_norm', 'peak_torque_norm', 'overshoot_pct')
    for key in compared:
        assert outcome.summary[key] == offline[key], key
    if block in ('reference', 'initial', 'plant'):
        # The block's values are not the defaults: leaving it out changes the run.
        assert offline['final_attitude_error'] != full['final_attitude_error']
