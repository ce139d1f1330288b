"""Commanded rate and acceleration of eq. (44) against MRP kinematics and finite differences."""

import numpy as np
from pendulum3d_ros.core.attitude import mrp_rate
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.reference import batches_due, ConstantReference, SinusoidReference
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


@pytest.mark.parametrize('period, batch', [(10, 10), (1, 10), (25, 10), (10, 1), (100, 7)])
def test_batches_keep_the_commands_ahead_of_each_clock_and_send_each_stamp_once(period, batch):
    dt = 7
    lead = (period + 2 * batch) * dt
    sent, covered = None, []
    clocks = list(range(0, 300, period))
    for c in clocks[:1] + clocks + clocks[-1:]:      # the first and the last re-sent
        for start in batches_due(sent, c * dt, lead, dt, batch):
            sent = (start, start + (batch - 1) * dt)
            covered += range(start, sent[1] + 1, dt)
        # Every state until the next clock has its command, with two batches to spare.
        assert covered[-1] >= (c + period + 2 * batch) * dt
    assert covered == list(range(0, covered[-1] + dt, dt))   # each stamp once, none skipped
    assert covered[-1] < (clocks[-1] + period + 3 * batch) * dt   # no further ahead than that


def test_a_clock_outside_what_was_sent_starts_the_batches_at_its_stamp():
    sent, lead = (100, 190), 300                     # ten steps of 10 ns, 30 steps ahead
    assert batches_due(sent, 100, lead, 10, 10) == [200, 300, 400]    # up to 100 + 300
    assert batches_due(sent, 0, 100, 10, 10) == []                    # within the lead before
    assert batches_due(sent, 190, 0, 10, 10) == []                    # out through 190 already
    assert batches_due(sent, 500, 0, 10, 10) == [500]                 # fallen behind: a jump
    assert batches_due(sent, 0, 50, 10, 10) == [0]                    # a new run
    assert batches_due(None, 30, 0, 10, 10) == [30]                   # the first clock
