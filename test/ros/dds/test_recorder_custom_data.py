"""The recorder's custom_data parameter: in the bag's metadata; a malformed item refused."""

import signal
import subprocess
import time

from helpers.processes import claim_domains
from pendulum3d_ros import bag
from pendulum3d_ros.ros.environment import executable, ros_environment


# Fast DDS refuses domain ids above 232 (its port formula overflows), so of 231-240 only two.
DOMAIN_ID = claim_domains()


def _recorder(tmp_path, name, *parameters):
    env = ros_environment(domain_id=DOMAIN_ID)
    env['PYTHONUNBUFFERED'] = '1'
    log = open(tmp_path / f'{name}.log', 'w')
    command = [str(executable('recorder')), '--ros-args',
               '-p', f'output:={tmp_path / name}']
    for parameter in parameters:
        command += ['-p', parameter]
    return subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT), log


def test_recorder_writes_its_custom_data_parameter(tmp_path):
    process, log = _recorder(
        tmp_path, 'run', 'custom_data:=[scenario=upright, controller=gptsmc, dt=0.001, '
        'T_c=4.0, note=a=b]')
    try:
        deadline = time.monotonic() + 20.0
        while 'recording to' not in (tmp_path / 'run.log').read_text():
            assert process.poll() is None, (tmp_path / 'run.log').read_text()
            assert time.monotonic() < deadline, 'the recorder did not start'
            time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        assert process.wait(20.0) == 0, (tmp_path / 'run.log').read_text()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        log.close()
    expected = {'scenario': 'upright', 'controller': 'gptsmc', 'dt': '0.001', 'T_c': '4.0',
                'note': 'a=b'}
    assert bag.read_metadata(tmp_path / 'run')['custom_data'] == expected


def test_recorder_refuses_a_malformed_custom_data_item(tmp_path):
    process, log = _recorder(tmp_path, 'run', 'custom_data:=[scenario=upright, T_c]')
    try:
        assert process.wait(20.0) == 2
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        log.close()
    text = (tmp_path / 'run.log').read_text()
    assert "item 'T_c' is not key=value" in text
    assert not (tmp_path / 'run').exists()
