"""
The plant's inertia read about the pivot or the centre of mass (perturbation.inertia_about).

The parallel-axis result is checked against the inertia of a cloud of point masses summed
directly about both points; the physical-body warning against the paper's numbers (whose
centroidal moments break A + B >= C) and a body that keeps it; one lockstep run over DDS
with the centroid reading against the offline run.
"""

import warnings

import numpy as np
from pendulum3d_ros.core.batch import simulate_batch
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.exceptions import NotABodyWarning, ParameterError
from pendulum3d_ros.core.perturbation import Perturbation, true_plant
from pendulum3d_ros.core.plant import (body_violation, centroidal_inertia, parallel_axis,
                                       PlantParams, principal_moments)
from pendulum3d_ros.core.simulation import simulate
import pytest

CENTROID = {'perturbation.inertia_about': 'centroid'}


def point_cloud_inertia(points, masses, about):
    """Return sum m_i (|x_i|^2 I - x_i x_i') of the points taken from `about`."""
    x = points - about
    return sum(m * (np.dot(v, v) * np.eye(3) - np.outer(v, v)) for m, v in zip(masses, x))


def test_the_parallel_axis_theorem_matches_a_body_summed_about_both_points():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(40, 3)) * (0.3, 0.2, 0.1) + (0.05, -0.02, 0.22)
    masses = rng.uniform(0.2, 1.5, 40)
    m = masses.sum()
    r = (masses[:, None] * points).sum(axis=0) / m          # centre of mass from the pivot 0
    j_c = point_cloud_inertia(points, masses, r)
    j_pivot = point_cloud_inertia(points, masses, np.zeros(3))
    got = parallel_axis(tuple(map(tuple, j_c)), float(m), tuple(r))
    np.testing.assert_allclose(got, j_pivot, rtol=1e-12, atol=1e-12)
    back = centroidal_inertia(PlantParams(mass=float(m), inertia=got, r_cm=tuple(r)))
    np.testing.assert_allclose(back, j_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(principal_moments(back), np.linalg.eigvalsh(j_c), rtol=1e-12)
    assert body_violation(PlantParams(mass=float(m), inertia=got, r_cm=tuple(r))) is None


def test_the_centroid_reading_of_the_papers_numbers():
    """J = diag(5.3, 9.5, 14.5) about the centre of mass is diag(6.7762, 10.9762, 14.5) at B."""
    sc = load_scenario('upright', parameters=CENTROID)
    actual = true_plant(sc.plant, sc.perturbation)
    m_r2 = 30.5 * 0.22 ** 2                                  # 1.4762 kg m^2
    np.testing.assert_allclose(actual.inertia, np.diag([5.3 + m_r2, 9.5 + m_r2, 14.5]),
                               rtol=1e-15)
    assert sc.plant.inertia == PlantParams().inertia        # the controller's model: J
    assert sc.perturbation.model_error


def test_an_inertia_no_body_has_is_said_once_by_the_rule_and_the_run_goes_on():
    # Fresh values, so no earlier test of this process has been warned about them already.
    paper = PlantParams(mass=30.5 + 1e-9)
    with pytest.warns(NotABodyWarning, match=r'triangle inequality A \+ B >= C'):
        assert true_plant(paper, Perturbation()) is paper
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        true_plant(paper, Perturbation())                   # said once
        true_plant(paper, Perturbation(inertia_about='centroid'))   # a body: nothing said
    assert '3.824, 8.024, 14.5' in body_violation(paper)


def test_an_unknown_reading_is_refused_naming_the_parameter():
    with pytest.raises(ParameterError, match='perturbation.inertia_about must be pivot or '
                                             "centroid, got 'com'"):
        Perturbation(inertia_about='com')


def test_the_batch_engine_runs_the_centroid_reading_as_the_offline_simulator():
    sc = load_scenario('upright', duration=1.0, parameters=CENTROID)
    offline = simulate(sc).final_state
    batch = simulate_batch(sc, [sc.initial_state[0]], [sc.initial_state[1]])
    np.testing.assert_allclose(batch.final_p[0], offline[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch.final_w[0], offline[1], rtol=0, atol=1e-12)
    pivot = simulate(load_scenario('upright', duration=1.0)).final_state
    assert np.abs(np.subtract(pivot[1], offline[1])).max() > 1e-3     # the reading acted
