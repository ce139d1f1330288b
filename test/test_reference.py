"""Commanded rate and acceleration of eq. (44) against MRP kinematics and finite differences."""

import numpy as np
from pendulum3d_ros.core.attitude import mrp_rate
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.reference import ConstantReference, next_batch, SinusoidReference
import pytest

H = 1e-5


@pytest.mark.parametrize('t', [0.0, 0.7, 3.3, 12.9])
def test_sinusoid_rate_reproduces_the_mrp_derivative(t):
    reference = SinusoidReference()
    command = reference.at(t)
    p_dot = (np.array(reference.at(t + H).p) - reference.at(t - H).p) / (2 * H)
    np.testing.assert_allclose(mrp_rate(command.p, command.w), p_dot, atol=1e-10)
    w_dot = (np.array(reference.at(t + H).w) - reference.at(t - H).w) / (2 * H)
    np.testing.assert_allclose(command.w_dot, w_dot, atol=1e-9)


def test_sinusoid_is_eq44():
    command = SinusoidReference().at(2.0)
    np.testing.assert_allclose(command.p, 0.1 * np.cos(np.array([0.5, 0.6, 0.4]) * 2.0))


def test_large_offset_sinusoid_rate():
    """The rate formulas hold where Sigma is far from the identity, too."""
    reference = SinusoidReference(amplitude=(0.3, 0.2, 0.4), frequency=(1.0, 2.0, 0.7),
                                  phase=(0.1, 0.2, 0.3), offset=(0.4, -0.3, 0.2))
    for t in (0.2, 1.1):
        command = reference.at(t)
        w_dot = (np.array(reference.at(t + H).w) - reference.at(t - H).w) / (2 * H)
        np.testing.assert_allclose(command.w_dot, w_dot, atol=1e-8)


def test_constant_reference_has_no_rate():
    command = ConstantReference(p=(0.1, 0.0, 0.0)).at(5.0)
    assert command.w == (0.0, 0.0, 0.0) and command.w_dot == (0.0, 0.0, 0.0)


def test_bad_reference_refused():
    with pytest.raises(ParameterError, match=r'sinusoid.frequency must have 3 elements'):
        SinusoidReference(frequency=(1.0, 2.0))
    with pytest.raises(ParameterError, match=r'constant.p\[2\] must be finite'):
        ConstantReference(p=(0.0, 0.0, float('nan')))
    with pytest.raises(ParameterError, match=r'sinusoid.frequency\[0\] = 1e\+308 with '
                       r'sinusoid.amplitude\[0\] = 0.1 commands .* must be <= 1e\+06'):
        SinusoidReference(frequency=(1e308, 0.5, 0.5))


def test_batches_cover_every_step_one_ahead_and_send_each_stamp_once():
    dt, batch = 7, 10
    sent, covered = None, []
    for k in list(range(45)) + [44, 44]:             # in order, then the last one re-sent
        start = next_batch(sent, k * dt, dt)
        if start is not None:
            sent = (start, start + (batch - 1) * dt)
            covered += range(start, sent[1] + 1, dt)
        assert k * dt in covered and (k + 1) * dt in covered    # the next command is out
    assert covered == list(range(0, 50 * dt, dt))            # each stamp once, none skipped


def test_a_state_outside_the_last_batch_starts_one_at_its_stamp():
    sent = (100, 190)                                # ten steps of 10 ns
    assert next_batch(sent, 100, 10) is None         # a duplicate of the batch's first
    assert next_batch(sent, 180, 10) is None
    assert next_batch(sent, 190, 10) == 200          # the batch's last: the next batch
    assert next_batch(sent, 50, 10) == 50            # stale
    assert next_batch(sent, 0, 10) == 0              # a new run
    assert next_batch(sent, 500, 10) == 500          # a jump ahead
    assert next_batch(None, 30, 10) == 30            # the first state
