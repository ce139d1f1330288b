"""
Attitude commands: a constant attitude and the sinusoid of eq. (44), with analytic rates.

A command carries the MRP p_c(t), the commanded body rate w_c and its derivative. From the
MRP kinematics (eq. 4), p_c' = 1/4 Sigma(p_c) w_c, so

    w_c  = 4 M p_c',   M = Sigma(p_c)^-1 = Sigma(p_c)' / (1 + p_c'p_c)^2
    w_c' = 4 (M' p_c' + M p_c''),
    M'   = Sigma'(p_c)' / (1 + p'p)^2 - 4 (p'p') Sigma(p_c)' / (1 + p'p)^3,
    Sigma' = -2 (p'p') I + 2 [p' x] + 2 (p' p^T + p p'^T).
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import List, Optional, Tuple

from pendulum3d_ros.core import checks
from pendulum3d_ros.core.attitude import sigma, skew
from pendulum3d_ros.core.error_dynamics import Command
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.param_field import described
from pendulum3d_ros.core.vec3 import (add, dot, IDENTITY, mat_add, mat_scale, matvec, outer, scale,
                                      transpose, Vec, ZERO)


class ReferenceKind(enum.Enum):
    """Shape of the attitude command."""

    CONSTANT = 'constant'
    SINUSOID = 'sinusoid'


@dataclass(frozen=True)
class ConstantReference:
    """Hold the attitude p_c (MRP) with zero rate."""

    p: Vec = described(ZERO, 'commanded MRP of the constant shape')

    def __post_init__(self):
        object.__setattr__(self, 'p', checks.finite_vector('constant.p', self.p))

    def at(self, t: float) -> Command:
        return Command(p=self.p)


#: The largest |amplitude| frequency^2 of a sinusoid command [1/s^2].
MAX_ACCELERATION = 1e6


@dataclass(frozen=True)
class SinusoidReference:
    """
    p_c,i(t) = offset_i + amplitude_i cos(frequency_i t + phase_i) (eq. 44).

    The paper's command is amplitude 0.1, frequency (0.5, 0.6, 0.4) rad/s, zero phase and
    offset.
    """

    amplitude: Vec = described((0.1, 0.1, 0.1), 'eq. (44) amplitude per MRP component')
    frequency: Vec = described((0.5, 0.6, 0.4), 'eq. (44) angular frequency [rad/s]')
    phase: Vec = described(ZERO, 'eq. (44) phase [rad]')
    offset: Vec = described(ZERO, 'eq. (44) offset')

    def __post_init__(self):
        for name in ('amplitude', 'frequency', 'phase', 'offset'):
            object.__setattr__(self, name,
                               checks.finite_vector(f'sinusoid.{name}', getattr(self, name)))
        for i, (a, f) in enumerate(zip(self.amplitude, self.frequency)):
            # The commanded acceleration is amplitude frequency^2: keep it a number.
            if not abs(a) * f * f <= MAX_ACCELERATION:
                raise ParameterError(
                    f'sinusoid.frequency[{i}] = {f:g} with sinusoid.amplitude[{i}] = {a:g} '
                    f'commands an MRP acceleration of {abs(a) * f * f:g}, must be <= '
                    f'{MAX_ACCELERATION:g}')

    def mrp_and_derivatives(self, t: float) -> tuple:
        """Return p_c, p_c', p_c'' at t."""
        a, f, ph, o = self.amplitude, self.frequency, self.phase, self.offset
        c = [math.cos(f[i] * t + ph[i]) for i in range(3)]
        s = [math.sin(f[i] * t + ph[i]) for i in range(3)]
        p = tuple(o[i] + a[i] * c[i] for i in range(3))
        p_dot = tuple(-a[i] * f[i] * s[i] for i in range(3))
        p_ddot = tuple(-a[i] * f[i] * f[i] * c[i] for i in range(3))
        return p, p_dot, p_ddot

    def at(self, t: float) -> Command:
        p, p_dot, p_ddot = self.mrp_and_derivatives(t)
        return command_from_mrp(p, p_dot, p_ddot)


def command_from_mrp(p: Vec, p_dot: Vec, p_ddot: Vec) -> Command:
    """Return the command with the body rate and acceleration that realise p(t)."""
    k = 1.0 + dot(p, p)
    pdp = dot(p, p_dot)
    sigma_t = transpose(sigma(p))
    m = mat_scale(1.0 / k ** 2, sigma_t)
    sigma_dot_t = mat_add(mat_add(mat_scale(-2.0 * pdp, IDENTITY), mat_scale(-2.0, skew(p_dot))),
                          mat_scale(2.0, mat_add(outer(p, p_dot), outer(p_dot, p))))
    m_dot = mat_add(mat_scale(1.0 / k ** 2, sigma_dot_t), mat_scale(-4.0 * pdp / k ** 3, sigma_t))
    w = scale(4.0, matvec(m, p_dot))
    w_dot = scale(4.0, add(matvec(m_dot, p_dot), matvec(m, p_ddot)))
    return Command(p=p, w=w, w_dot=w_dot)


Reference = ConstantReference | SinusoidReference


def batches_due(sent: Optional[Tuple[int, int]], ns: int, lead_ns: int, dt_ns: int,
                batch: int) -> List[int]:
    """
    Return the first stamps of the batches of `batch` commands to send at sim time `ns`.

    `sent` is (first, last) stamp of the last batch sent. The commands must be out through
    ns + `lead_ns`: the batches after the last one, until they are. A time outside what was
    sent (past its last stamp: fallen behind; before its first by more than the lead: a new
    run) starts them at `ns` itself; None (nothing sent yet) too.
    """
    if sent is None or ns > sent[1] or ns < sent[0] - lead_ns:
        start = ns
    else:
        start = sent[1] + dt_ns
    starts = []
    while start <= ns + lead_ns:
        starts.append(start)
        start += batch * dt_ns
    return starts
