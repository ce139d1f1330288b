"""The paper's two scenarios through the offline simulator, and `pendulum3d simulate`."""

import functools
import json
import subprocess

import numpy as np
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.ros.environment import executable
import pytest

JSON_KEYS = {'scenario', 'controller', 'laws', 'integrator', 'dt', 'duration', 'steps',
             'unjoined', 'wall_time_s',
             'settling_time_s', 'attitude_error_at_tc', 'final_attitude_error',
             'max_sliding_norm', 'peak_torque_norm', 'overshoot_pct', 'torque_tv_after_settle'}


@functools.lru_cache(maxsize=None)
def run(scenario, controller):
    return simulate(load_scenario(scenario, controller=controller, duration=10.0))


@pytest.mark.parametrize('scenario', ['upright', 'tracking'])
def test_gptsmc_settles_before_the_predefined_time(scenario):
    result = run(scenario, 'gptsmc')
    summary = result.summary
    assert summary['settling_time_s'] is not None
    assert summary['settling_time_s'] < 4.0          # T_c
    assert summary['attitude_error_at_tc'] < 1e-3
    # Sliding from the first instant: s stays in the boundary layer all along.
    assert summary['max_sliding_norm'] < 1e-3
    assert np.linalg.norm(result.series.s[0]) < 1e-12


def test_gptsmc_settles_first_on_upright():
    settle = {c: run('upright', c).summary['settling_time_s']
              for c in ('gptsmc', 'gsmc', 'gfntsmc')}
    assert None not in settle.values(), settle
    assert settle['gptsmc'] < settle['gsmc'] and settle['gptsmc'] < settle['gfntsmc'], settle


@pytest.mark.parametrize('controller', ['gsmc', 'gfntsmc'])
def test_comparison_laws_also_slide_and_converge(controller):
    summary = run('upright', controller).summary
    assert summary['max_sliding_norm'] < 1e-3
    assert summary['final_attitude_error'] < 1e-3


def test_no_overshoot_on_upright():
    """Section 4: 'None of the controllers present overshoot' (beyond disturbance ripple)."""
    for controller in ('gptsmc', 'gsmc', 'gfntsmc'):
        assert run('upright', controller).summary['overshoot_pct'] < 0.1


def test_rk4_and_euler_agree_on_the_outcome():
    rk4 = simulate(load_scenario('upright', integrator='rk4', duration=5.0)).summary
    assert rk4['settling_time_s'] == pytest.approx(run('upright', 'gptsmc').summary[
        'settling_time_s'], abs=0.02)


def test_simulate_cli_json(tmp_path):
    out = tmp_path / 'summary.json'
    completed = subprocess.run(
        [str(executable('pendulum3d')), 'simulate', '--scenario', 'tracking',
         '--controller', 'gsmc', '--duration', '3', '--json', str(out)],
        capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    assert 'tracking / gsmc' in completed.stdout
    summary = json.loads(out.read_text())
    assert set(summary) == JSON_KEYS
    assert summary['steps'] == 3000 and summary['controller'] == 'gsmc'
    assert [law['controller'] for law in summary['laws']] == ['gsmc']


def test_simulate_cli_refuses_bad_gain():
    completed = subprocess.run(
        [str(executable('pendulum3d')), 'simulate', '--set', 'gptsmc.p1=0.6'],
        capture_output=True, text=True, timeout=120)
    assert completed.returncode == 2
    assert 'gptsmc.p1 must lie in (0, 0.5), got 0.6' in completed.stderr
