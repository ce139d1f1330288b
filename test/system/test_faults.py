"""
The fault campaign in its quick form (`python -m benchmarks.fault_campaign --quick`).

Every family over real DDS: no crash, no hang, nothing lost without a word, every outcome the
expected one.
"""

import json
import subprocess
import sys

from helpers.paths import REPO
from helpers.processes import claim_domains
from pendulum3d_ros.ros.environment import ros_environment


def test_quick_campaign_has_no_crash_hang_or_silent_loss(tmp_path):
    out = tmp_path / 'faults.json'
    # The campaign takes one domain per run (about 15) from `first` on.
    first = claim_domains(20)
    result = subprocess.run([sys.executable, '-m', 'benchmarks.fault_campaign', '--quick',
                             '--json', str(out), '--domain-id', str(first),
                             '--keep', str(tmp_path / 'runs')],
                            cwd=REPO, env=ros_environment(first), capture_output=True,
                            text=True, timeout=900)
    assert out.exists(), f'the campaign wrote no table:\n{result.stderr[-4000:]}'
    families = {f['name']: f for f in json.loads(out.read_text())['families']}
    assert list(families) == ['parameters', 'messages', 'processes', 'storage', 'soak']
    for name, family in families.items():
        assert family['trials'] > 0, name
        assert (family['crashes'], family['hangs'], family['lost']) == (0, 0, 0), family
        assert family['problems'] == [], family
        assert not any(k.startswith('NOT') or 'NO ' in k for k in family['outcomes']), family
    parameters = families['parameters']['outcomes']
    assert 'accepted' not in parameters and 'refused, reason incomplete' not in parameters
    assert parameters['loop equals the undisturbed run'] == 1
    messages = families['messages']['outcomes']
    # The reference reads no state (it follows /clock): the plant and the controller count.
    for node, reasons in (('plant', ('not finite', 'too large', 'wrong frame', 'undecodable')),
                          ('controller', ('not finite', 'not a rotation', 'wrong frame',
                                          'undecodable', 'future'))):
        for reason in reasons:
            # Every one, or (a reader starved by the machine's load drops the oldest of its
            # keep-last queue) some: never none, never more.
            assert any(k.startswith(f'{node} counted every {reason}')
                       or k.startswith(f'{node} counted {reason}, ') for k in messages), (
                node, reason, messages)
    for outcome in ('plant state and torques finite', 'loop resumed and converged',
                    'best-effort publisher recorded'):
        assert messages[outcome] == 1, messages
    processes = families['processes']['outcomes']
    # Eight trials; the count of states lost and counted by the recorder (its SIGSTOP, or the
    # load) is not a trial.
    assert sum(v for k, v in processes.items() if not k.startswith('states lost')) == 8
    for node in ('controller', 'reference', 'recorder'):
        assert any(k.startswith(f'{node} SIGKILL: exit 1 naming the node') for k in processes)
    for node in ('controller', 'reference', 'monitor'):
        assert any(k.startswith(f'{node} SIGSTOP: run finished, exit 0') for k in processes)
    # A recorder stopped longer than the writers keep loses messages: counted and named.
    assert any(k.startswith(('recorder SIGSTOP: run finished, exit 0',
                             'recorder SIGSTOP: exit 1 naming what the recorder lost'))
               for k in processes), processes
    storage = families['storage']['outcomes']
    assert storage == {
        'full filesystem: clear error, exit 1 naming recorder, bag readable up to the error': 1,
        'folder removed: clear error, exit 1 naming recorder': 1,
        'folder moved: clear error, exit 1 naming recorder, bag readable up to the error': 1}
    assert set(families['soak']['outcomes']) == {
        'rss flat (<= 10 MiB)', 'shm flat', 'rate steady (drift <= 1 %)',
        'exit 0, bag complete'}
    assert result.returncode == 0, result.stderr[-3000:]
