"""
The perturbations of core/perturbation.py against independent references.

The reference is the core's pieces replayed open loop on a run's own series: the plant's step
from the start under the applied torques (the attitudes the run must have), and ControlStep,
the controller node's step, on the states the law saw (the torques it must have answered).
Zero perturbation is both bit for bit; the delay and the model error are what they say there;
each perturbation does what it says against numpy/scipy computing the same thing another way;
a batch row equals the scalar run with the same noise seed (to 1e-10 of the scale here, bit for
bit where numpy's dispatch is narrowed to the C library's rounding, the last test); and the
plant node applies them as the offline simulator (test/ros/dds/test_perturbation_dds.py).
"""

from dataclasses import replace
import hashlib
import os
import subprocess
import sys

import numpy as np
from pendulum3d_ros.core.attitude import via_quaternion
from pendulum3d_ros.core.batch import simulate_batch
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.control_step import ControlStep
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.perturbation import (Perturbation, rotation_matrix, saturate, Sensor,
                                              true_plant, with_value)
from pendulum3d_ros.core.plant import step
from pendulum3d_ros.core.simulation import dt_nanoseconds, simulate
import pytest
from scipy.spatial.transform import Rotation

SERIES = ('p', 'w', 'x1', 's', 'u', 'u_applied')
BIT_ENV = 'PENDULUM3D_PERTURBATION_BIT_RERUN'


def scenario(law='gsmc', duration=1.0, **perturbation):
    parameters = {f'perturbation.{k}': v for k, v in perturbation.items()}
    return load_scenario('upright', controller=law, duration=duration, parameters=parameters)


def plant_replay(sc, applied, plant=None):
    """Return the attitudes core.plant's step gives from the start under `applied`, open loop."""
    dt_ns = dt_nanoseconds(sc.dt)
    x, ps = sc.initial_state, []
    for k, u in enumerate(applied):
        ps.append(x[0])
        x = step(k * dt_ns * 1e-9, x, tuple(u), dt_ns * 1e-9, plant or sc.plant, sc.integrator)
    return np.array(ps)


def law_replay(sc, p, w):
    """Return the torques ControlStep answers to the states (p, w), open loop, unmeasured."""
    control = ControlStep(sc.controller, sc.plant)
    dt_ns = dt_nanoseconds(sc.dt)
    us = []
    for k, state in enumerate(zip(p, w)):
        command = sc.reference.at(k * dt_ns * 1e-9)
        seen = replace(command, p=via_quaternion(command.p))
        us.append(control.answer(k * dt_ns, via_quaternion(tuple(state[0])), tuple(state[1]),
                                 seen).output.u)
    return np.array(us)


def arrays(result):
    return {name: np.array(getattr(result.series, name)) for name in SERIES}


def digest(result) -> str:
    return hashlib.sha256(b''.join(arrays(result)[n].tobytes() for n in SERIES)).hexdigest()


@pytest.mark.parametrize('law', ['gptsmc', 'gsmc', 'gfntsmc'])
def test_zero_perturbation_is_the_loop_as_before_bit_for_bit(law):
    sc = scenario(law)
    result = simulate(sc)
    a = arrays(result)
    u = law_replay(sc, a['p'], a['w'])
    assert np.array_equal(a['u_applied'], u)
    assert np.array_equal(a['u'], u)
    assert np.array_equal(a['p'], plant_replay(sc, u))
    # Every field written out at its zero (or scale 1) is the same run, hash for hash.
    explicit = scenario(law, saturation=0.0, delay_steps=0, mass_scale=1.0, inertia_scale=1.0,
                        inertia_rotation=0.0, r_cm_scale=1.0, attitude_noise=0.0,
                        rate_noise=0.0, disturbance_scale=1.0, disturbance_frequency_scale=1.0)
    assert explicit.perturbation == Perturbation()
    assert true_plant(sc.plant, explicit.perturbation) is sc.plant
    assert digest(simulate(explicit)) == digest(result)


def test_a_saturation_far_above_the_peak_torque_is_none():
    clean = simulate(scenario('gptsmc'))
    peak = clean.summary['peak_torque_norm']
    limited = simulate(scenario('gptsmc', saturation=100.0 * peak))
    assert digest(limited) == digest(clean)
    assert {k: v for k, v in limited.summary.items() if k != 'wall_time_s'} == \
        {k: v for k, v in clean.summary.items() if k != 'wall_time_s'}


@pytest.mark.parametrize('per_axis', [False, True])
def test_a_saturation_below_the_peak_clips_the_applied_torque(per_axis):
    peak = simulate(scenario('gptsmc', 3.0)).summary['peak_torque_norm']
    limit = 0.8 * peak
    result = simulate(scenario('gptsmc', 3.0, saturation=limit, per_axis=per_axis))
    a = arrays(result)
    u, applied = a['u'], a['u_applied']
    if per_axis:
        assert np.abs(applied).max() <= limit
        assert np.array_equal(applied, np.clip(u, -limit, limit))
        assert (np.abs(u) > limit).any()
    else:
        n, n_applied = np.linalg.norm(u, axis=1), np.sqrt((applied ** 2).sum(axis=1))
        over = n > limit
        assert over.any() and (~over).any()
        assert n_applied.max() <= limit                    # exactly, as the plant computes |u|
        assert np.array_equal(applied[~over], u[~over])
        np.testing.assert_allclose(n_applied[over], limit, rtol=1e-14)
        np.testing.assert_allclose(applied[over] / n_applied[over, None],
                                   u[over] / n[over, None], rtol=0, atol=1e-14)
        assert result.summary['peak_torque_norm'] <= limit


def test_saturate_on_arrays_is_the_norm_clip():
    rng = np.random.default_rng(3)
    u = rng.normal(scale=10.0, size=(3, 100000))
    v = np.array(saturate(tuple(u), 7.0))
    n = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    assert np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).max() <= 7.0
    np.testing.assert_allclose(v, u * np.minimum(1.0, 7.0 / n), rtol=1e-15, atol=0)


def test_delay_zero_is_today_and_one_shifts_the_applied_torque_by_a_step():
    sc0, sc1 = scenario('gsmc'), scenario('gsmc', delay_steps=1)
    assert digest(simulate(replace(sc0, perturbation=Perturbation(delay_steps=0)))) == \
        digest(simulate(sc0))
    a = arrays(simulate(sc1))
    u = law_replay(sc0, a['p'], a['w'])
    assert np.array_equal(a['u_applied'], np.concatenate([np.zeros((1, 3)), u[:-1]]))
    assert np.array_equal(a['p'], plant_replay(sc0, a['u_applied']))
    assert np.array_equal(a['u_applied'][0], [0.0, 0.0, 0.0])
    assert np.array_equal(a['u_applied'][1:], a['u'][:-1])


def test_model_error_acts_on_the_plant_only():
    sc = scenario('gsmc', mass_scale=1.2, inertia_scale=0.9, r_cm_scale=1.1, disturbance_scale=3.0,
                  disturbance_frequency_scale=2.0)
    nominal = sc.plant
    plant = replace(nominal, mass=1.2 * 30.5, r_cm=(0.0, 0.0, 1.1 * 0.22),
                    inertia=((0.9 * 5.3, 0, 0), (0, 0.9 * 9.5, 0), (0, 0, 0.9 * 14.5)),
                    disturbance=replace(nominal.disturbance, amplitude=(0.3, 0.3, 0.3),
                                        frequency=1.0))
    a = arrays(simulate(sc))
    np.testing.assert_allclose(a['p'], plant_replay(sc, a['u_applied'], plant), rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(a['u_applied'], law_replay(sc, a['p'], a['w']), rtol=0,
                               atol=1e-9)
    assert not np.allclose(a['p'], arrays(simulate(scenario('gsmc')))['p'], atol=1e-6)


def test_the_inertia_rotation_is_scipys_about_the_diagonal_axis():
    axis = np.ones(3) / np.sqrt(3.0)
    for angle in (0.3, -1.0, np.pi / 2):
        np.testing.assert_allclose(rotation_matrix(angle),
                                   Rotation.from_rotvec(angle * axis).as_matrix(), atol=1e-15)
    plant = true_plant(scenario().plant, Perturbation(inertia_rotation=0.4))
    j = np.array(plant.inertia)
    assert abs(j[0][1]) > 0.1
    np.testing.assert_allclose(np.linalg.eigvalsh(j), [5.3, 9.5, 14.5], rtol=1e-14)


def test_the_noise_streams_have_the_sigma_they_say():
    pt = Perturbation(attitude_noise=0.01, rate_noise=0.02, noise_seed=5)
    sensor = Sensor(pt, [5, 6])
    p = (np.full(2, 0.1), np.full(2, -0.2), np.full(2, 0.05))
    angles, rates = [], []
    for k in range(4000):
        q, w = sensor.measure(k, p, (np.zeros(2),) * 3)
        # The angle between seen and true attitudes, from the DCMs: D_seen D'.
        for row in range(2):
            seen = Rotation.from_quat([q[1][row], q[2][row], q[3][row], q[0][row]])
            true = Rotation.from_mrp([p[0][row], p[1][row], p[2][row]])
            angles.append((seen * true.inv()).magnitude())
        rates.append(np.array(w))
    # |n| of a 3D standard normal has mean 2 sqrt(2 / pi).
    assert np.mean(angles) == pytest.approx(0.01 * 2 * np.sqrt(2 / np.pi), rel=0.03)
    assert np.std(np.concatenate(rates, axis=None)) == pytest.approx(0.02, rel=0.03)
    first = Sensor(pt, [6])
    blocks = np.array([first.draws(k)[:, 0] for k in range(2500)])
    assert np.array_equal(blocks, np.random.default_rng(6).standard_normal((3000, 6))[:2500])


def test_noise_shrinking_to_zero_converges_to_the_clean_run():
    clean = arrays(simulate(scenario('gsmc')))['p']
    errors = [np.abs(arrays(simulate(scenario('gsmc', attitude_noise=s, rate_noise=s)))['p']
                     - clean).max() for s in (1e-4, 1e-7, 1e-10)]
    assert errors[0] > 1e-6
    assert errors[0] > 100 * errors[1] > 1e4 * errors[2]
    assert errors[2] < 1e-9


FAMILIES = [{'saturation': 40.0}, {'saturation': 15.0, 'per_axis': True},
            {'attitude_noise': 2e-3, 'rate_noise': 5e-3, 'noise_seed': 11},
            {'delay_steps': 3}, {'mass_scale': 1.3, 'inertia_rotation': 0.3, 'r_cm_scale': 0.8},
            {'disturbance_scale': 5.0, 'disturbance_frequency_scale': 3.0}]


@pytest.mark.parametrize('law', ['gsmc', 'gptsmc'])
@pytest.mark.parametrize('family', FAMILIES, ids=lambda f: '+'.join(f))
def test_a_batch_row_equals_the_scalar_run_with_its_seed(family, law):
    exact = bool(os.environ.get(BIT_ENV))
    sc = scenario(law, 0.3, **family)
    rng = np.random.default_rng(1)
    p0 = Rotation.random(3, random_state=rng).as_mrp() * 0.5
    w0 = rng.uniform(-0.5, 0.5, (3, 3))
    result = simulate_batch(sc, p0, w0, record=True, lift_limit=3.0)
    for row in range(3):
        pt = replace(sc.perturbation, noise_seed=sc.perturbation.noise_seed + row)
        one = arrays(simulate(replace(sc, perturbation=pt,
                                      initial_state=(tuple(p0[row]), tuple(w0[row])))))
        for name in SERIES:
            got = result.series[name][:, row]
            if exact:
                assert np.array_equal(got, one[name]), (name, row)
            else:
                scale = max(1.0, np.abs(one[name]).max())
                assert np.abs(got - one[name]).max() <= 1e-10 * scale, (name, row)


@pytest.mark.timeout(900)
def test_batch_rows_equal_scalar_runs_bit_for_bit_with_numpys_dispatch_narrowed():
    """Re-run the batch cross-check with numpy on its baseline code paths: equal exactly."""
    if os.environ.get(BIT_ENV):
        pytest.skip('this is the re-run: it starts no other')
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    features = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=' '.join(features), **{BIT_ENV: '1'})
    env.pop('NPY_ENABLE_CPU_FEATURES', None)
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           '-k', 'batch_row_equals', __file__], env=env, capture_output=True,
                          text=True, timeout=850)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
    assert f'{2 * len(FAMILIES)} passed' in done.stdout, done.stdout[-2000:]


def test_a_params_file_block_and_set_carry_the_perturbation(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('plant:\n  ros__parameters:\n    perturbation:\n      saturation: 30.0\n'
                    '      delay_steps: 2\n      per_axis: true\n')
    sc = load_scenario(str(path))
    assert sc.perturbation == Perturbation(saturation=30.0, delay_steps=2, per_axis=True)
    assert scenario(rate_noise=0.5).perturbation.rate_noise == 0.5


@pytest.mark.parametrize('values, error, match', [
    ({'perturbation.saturaton': 1.0}, ParameterError, r'perturbation.saturaton: no node '
     r'of the set has this parameter.*perturbation.saturation'),
    ({'perturbation.saturation': -1.0}, ParameterError, r'perturbation.saturation'),
    ({'perturbation.attitude_noise': 5.0}, ParameterError,
     r'perturbation.attitude_noise must lie in \[0, 1\]'),
    ({'perturbation.delay_steps': 1.5}, ParameterError, r'delay_steps must be a integer'),
    ({'perturbation.mass_scale': 0.0}, ParameterError, r'perturbation.mass_scale'),
])
def test_bad_perturbations_are_refused_by_name(values, error, match):
    with pytest.raises(error, match=match):
        load_scenario('upright', parameters=values)


def test_with_value_names_what_is_wrong():
    with pytest.raises(ParameterError, match=r"unknown perturbation 'noise'; known: saturation"):
        with_value(Perturbation(), 'noise', 1.0)
    with pytest.raises(ParameterError, match='delay_steps must be whole numbers'):
        with_value(Perturbation(), 'delay_steps', 0.5)
    assert with_value(Perturbation(), 'delay_steps', 2.0).delay_steps == 2


def test_the_true_error_under_noise_is_the_attitude_not_the_measurement():
    result = simulate(scenario('gsmc', attitude_noise=0.05, noise_seed=2))
    p, x1 = np.array(result.series.p), np.array(result.series.x1)
    assert result.summary['final_attitude_error'] == pytest.approx(np.linalg.norm(p[-1]),
                                                                   rel=1e-12)
    assert abs(np.linalg.norm(x1[-1]) - np.linalg.norm(p[-1])) > 1e-3


def test_set_sends_the_perturbation_to_the_plant_and_not_the_controller():
    from pendulum3d_ros.ros.node_set import NodeSet
    sections = NodeSet.load('upright', parameters={'perturbation.saturation': 40,
                                                   'perturbation.per_axis': True,
                                                   'gptsmc.kappa': 1}).overrides()
    assert {k: v for k, v in sections['plant'].items() if k.startswith('perturbation.')} == {
        'perturbation.saturation': 40.0, 'perturbation.per_axis': True}
    assert type(sections['plant']['perturbation.saturation']) is float
    assert not any(k.startswith('perturbation.') for k in sections['controller'])
