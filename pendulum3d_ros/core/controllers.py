"""
The three global sliding mode laws: GPTSMC (the paper's), GSMC and GFNTSMC.

All three act on the regular form of `error_dynamics` (eq. 15-18), x1' = f1, x2' = f2 + B u + B d,
with B = J^-1 and df1/dx2 = Sigma(x1) / 4, so the common input matrix of eq. (33) is

    Delta = (df1/dx2 B)^-1 = 4 J Sigma(x1)^-1.

Each law is *global*: its sliding variable contains a term fixed at an anchor instant t0 that
makes s(t0) = 0, so there is no reaching phase. `anchor(t0, e)` may be called at any time (the
controller node re-anchors when the law or a gain changes); until then the first call of
`output` anchors at its own instant. The switching function is the paper's boundary-layer
sign(s) ~ s / (|s| + epsilon).

Each law is one piece of code for both paths: `xp` (a law's field, see `vec3`) supplies sqrt,
exp, powers and branches, so the controller node evaluates it on floats (`vec3.FloatMath`) and
the batch engine on vectors whose components are arrays of N trajectories (`batch.ArrayMath`).
`control` returns (v, s) with u = -Delta v; `output` applies Delta (`apply_delta`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import enum
from typing import Optional, Tuple, Union

from pendulum3d_ros.core import checks
from pendulum3d_ros.core.attitude import sigma_inverse
from pendulum3d_ros.core.error_dynamics import ErrorState
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.param_field import described
from pendulum3d_ros.core.plant import PlantParams
from pendulum3d_ros.core.vec3 import (add, dot, FloatMath, hadamard, Mat, matvec, scale, sub, Vec,
                                      ZERO)


class ControllerKind(enum.Enum):
    """Which law runs."""

    GPTSMC = 'gptsmc'
    GSMC = 'gsmc'
    GFNTSMC = 'gfntsmc'


class Variant(enum.Enum):
    """GPTSMC as derived by the chain rule (`consistent`) or as eq. (32) is printed."""

    CONSISTENT = 'consistent'
    PRINTED = 'printed'


def parse_enum(enum_type, name: str, value):
    """Return enum_type(value) or raise ParameterError listing the valid names."""
    if isinstance(value, enum_type):
        return value
    try:
        return enum_type(str(value).lower())
    except ValueError:
        valid = ', '.join(m.value for m in enum_type)
        raise ParameterError(f'{name} must be one of {valid}, got {value!r}') from None


@dataclass(frozen=True)
class ControlOutput:
    """What one control step produces."""

    u: Vec           # torque command u_b [N m]
    s: Vec           # sliding variable
    x1: Vec
    x2: Vec


def _sat(s: Vec, epsilon: float, xp=FloatMath) -> Vec:
    """Return s / (|s| + epsilon), the paper's smooth stand-in for s / |s|."""
    return scale(1.0 / (xp.sqrt(dot(s, s)) + epsilon), s)


def apply_delta(e: ErrorState, params: PlantParams, v: Vec) -> Vec:
    """Return -Delta v = -4 J Sigma(x1)^-1 v (eq. 33)."""
    return scale(-4.0, params.inertia_times(matvec(sigma_inverse(e.x1, e.sigma), v)))


def x2_drift_in_x1(e: ErrorState) -> Vec:
    """Return df1/dx1 f1 + df1/dx2 f2: the part of d(f1)/dt the control does not set."""
    return add(matvec(e.df1_dx1, e.f1), scale(0.25, matvec(e.sigma, e.f2)))


def eq37_rate(e: ErrorState, params: PlantParams, d: Vec, s: Vec, kappa: float,
              epsilon: float, xp=FloatMath) -> Vec:
    """Return df1/dx2 B d - kappa sat(s) = 1/4 Sigma(x1) J^-1 d - kappa sat(s) (eq. 37)."""
    return sub(scale(0.25, matvec(e.sigma, matvec(params.inertia_inv, d))),
               scale(kappa, _sat(s, epsilon, xp)))


#: The closed range of a gain parameter (what rclpy enforces; the laws' checks are stricter).
GAIN_RANGE = (0.0, 1e4)


# --- GPTSMC (eq. 24-33) ---------------------------------------------------------------------

@dataclass(frozen=True)
class GptsmcGains:
    """
    Gains of the predefined-time global sliding mode law (paper, section 4).

    T_c = 4 s, p1 = 0.45, T = 0.8 s and kappa = |d| + 0.05 with |d| = |(0.1, 0.1, 0.1)| are the
    paper's; epsilon = 0.001 is its boundary layer. delta = 1e-6 (not in the paper; 0 gives
    its exact law) removes the chattering after convergence and sits a decade inside both
    edges of the range where the settling time and the final error keep their targets
    (doc/decisions/0002, the sweep in doc/theory.md).
    """

    # Closed ranges rclpy enforces; the open bounds and cross-field rules are __post_init__'s.
    T_c: float = described(4.0, 'GPTSMC predefined time T_c [s], > T', *GAIN_RANGE)
    p1: float = described(0.45, 'GPTSMC exponent p1, 0 < p1 < 1/2', 0.0, 0.5)
    T: float = described(0.8, 'GPTSMC decay time T of P(t) [s], < T_c', *GAIN_RANGE)
    kappa: float = described(0.2232, 'GPTSMC switching gain kappa, > |df1/dx2| |B| rho '
                             '(eq. 40), > 0', *GAIN_RANGE)
    epsilon: float = described(1e-3, 'GPTSMC boundary layer of s / (|s| + epsilon), > 0',
                               *GAIN_RANGE)
    variant: Variant = described(Variant.CONSISTENT, 'GPTSMC form: consistent (chain rule) | '
                                 'printed (eq. 32 as printed)')
    delta: float = described(1e-6, 'GPTSMC regularization of g_p1: |x1| -> sqrt(|x1|^2 + '
                             'delta^2) (bounds dg/dx1, removes the chattering after '
                             "convergence); 0 = the paper's exact law, >= 0", *GAIN_RANGE)

    def __post_init__(self):
        T_c = checks.positive('T_c', self.T_c)
        T = checks.positive('T', self.T)
        if T_c <= T:
            raise ParameterError(f'T_c must exceed T: T_c = {T_c:g} s <= T = {T:g} s')
        object.__setattr__(self, 'T_c', T_c)
        object.__setattr__(self, 'T', T)
        object.__setattr__(self, 'p1', checks.in_open_interval('p1', self.p1, 0.0, 0.5))
        object.__setattr__(self, 'kappa', checks.positive('kappa', self.kappa))
        object.__setattr__(self, 'epsilon', checks.positive('epsilon', self.epsilon))
        object.__setattr__(self, 'variant', parse_enum(Variant, 'variant', self.variant))
        object.__setattr__(self, 'delta', checks.non_negative('delta', self.delta))


def g_p(x: Vec, T_c: float, p: float, delta: float = 0.0, xp=FloatMath) -> Vec:
    """
    Return the g_p of eq. (24), exp(rho^p) x / (T_c p rho^p), rho = sqrt(|x|^2 + delta^2).

    delta = 0 gives eq. (24) exactly (rho = |x|; g_p = 0 at x = 0). delta > 0 regularizes
    the norm, the usual smoothing of a fractional power (|x|^p -> (|x|^2 + delta^2)^(p/2)):
    g_p is unchanged where |x| >> delta and linear, with the bounded slope
    exp(delta^p) / (T_c p delta^p), inside |x| < delta, so its Jacobian no longer grows like
    |x|^-p at the origin. The trajectories then reach the ball |x| ~ delta within the
    predefined time and converge exponentially inside it: predefined-time ultimate
    boundedness in the sense of Jimenez-Rodriguez, Munoz-Vazquez, Sanchez-Torres, Defoort
    and Loukianov, "A Lyapunov-like characterization of predefined-time stability", IEEE
    Trans. Automatic Control 65(11), 2020 (the same group's g_p is eq. (24), ref. [46, 47]).
    """
    rho = xp.sqrt(dot(x, x) + delta * delta)
    zero = rho == 0.0
    rho = xp.where(zero, 1.0, rho)              # g_p(0) = 0; any finite rho keeps it so
    rp = xp.power(rho, p)
    return scale(xp.where(zero, 0.0, xp.exp(rp) / (T_c * p * rp)), x)


def g_p_jacobian(x: Vec, T_c: float, p: float, delta: float = 0.0, xp=FloatMath) -> Mat:
    """
    Return dg_p/dx = exp(rho^p) / (T_c p) [rho^-p I + p (1 - rho^-p) x x' / rho^2].

    rho = sqrt(|x|^2 + delta^2) (see g_p). g_p = a(rho) x with
    a = exp(rho^p) rho^-p / (T_c p) and d rho / dx = x' / rho, so dg/dx = a I + a'(rho) x x' / rho
    and a'(rho) = exp(rho^p) p (1 - rho^-p) / (T_c p rho). With delta = 0 it grows like
    |x|^-p at the origin, where it is returned as zero (it only ever multiplies vectors that
    vanish faster there); with delta > 0 it is bounded by exp(delta^p) / (T_c p delta^p).
    """
    rho = xp.sqrt(dot(x, x) + delta * delta)
    zero = rho == 0.0
    rho = xp.where(zero, 1.0, rho)
    rp = xp.power(rho, p)
    k = xp.where(zero, 0.0, xp.exp(rp) / (T_c * p))
    inv_rp = 1.0 / rp
    c = p * (1.0 - inv_rp) / (rho * rho)
    # k (rp^-1 I + c x x') without the identity's zeros (y + 0 = y): the same numbers for
    # less work.
    x0, x1, x2 = x
    m01, m02, m12 = k * (c * (x0 * x1)), k * (c * (x0 * x2)), k * (c * (x1 * x2))
    return ((k * (inv_rp + c * (x0 * x0)), m01, m02),
            (m01, k * (inv_rp + c * (x1 * x1)), m12),
            (m02, m12, k * (inv_rp + c * (x2 * x2))))


def decay_P(tau: float, T: float, xp=FloatMath) -> tuple:
    """Return (p(tau), dp/dtau) of eq. (29)-(30): (1 - tau/T)^2 on [0, T], zero after."""
    a = 1.0 - tau / T
    after = tau > T
    return xp.where(after, 0.0, a * a), xp.where(after, 0.0, -2.0 * a / T)


class _Law:
    """What every law shares: its torque from (v, s) of `control`, u = -Delta v (eq. 33)."""

    def output(self, t: float, e: ErrorState, params: PlantParams) -> ControlOutput:
        """Return the torque and s, anchoring here if not anchored yet."""
        if self.t0 is None:
            self.anchor(t, e)
        v, s = self.control(t, e)
        return ControlOutput(u=apply_delta(e, params, v), s=s, x1=e.x1, x2=e.x2)


class _SigmaAnchored(_Law):
    """A law with s = sigma(x1) - decay(t - t0) sigma(x1(t0)) and the s-dynamics of eq. (37)."""

    def anchor(self, t0: float, e: ErrorState) -> None:
        """Start the law at t0: sigma(x10) := sigma(x1(t0)), so that s(t0) = 0 (eq. 43)."""
        self.t0, self.sigma0 = t0, self.sigma_of(e)

    def designed_s_rate(self, t: float, e: ErrorState, params: PlantParams, d: Vec) -> Vec:
        """Return s' that the law is built to produce: eq. (37)."""
        return eq37_rate(e, params, d, self.sliding(t, e), self.gains.kappa, self.gains.epsilon,
                         self.xp)


@dataclass
class Gptsmc(_SigmaAnchored):
    """
    Predefined-time global sliding mode control (eq. 27-33).

    sigma(x1) = x1' + g_p1(x1) = f1 + g_p1(x1)                         (28)
    s = sigma(x1) - P(t) I_[0,T] sigma(x10),  P(t) = (1 - t/T)^2 I      (27), (29), (30)
    u = -Delta (df1/dx1 f1 + df1/dx2 f2 + dg/dx1 f1 - P' I_[0,T] sigma(x10) + kappa sat(s))

    which gives the s-dynamics of eq. (37), s' = df1/dx2 B d - kappa sat(s). sigma(x10) is a
    constant, so the printed term -P(t) I sigma'(x10) of eq. (32) is zero. The chain rule
    gives d g_p1(x1)/dt = dg/dx1 x1' = dg/dx1 f1; eq. (32) and (36) print dg/dx1 g_p1(x1)
    instead, which equals -d g/dt only where x1' = -g (the ideal motion after T), and even
    there with the opposite sign. `Variant.PRINTED` runs the law as printed; the README
    reports what it does.
    """

    gains: GptsmcGains = field(default_factory=GptsmcGains)
    t0: Optional[float] = None
    sigma0: Vec = ZERO
    xp: type = field(default=FloatMath, repr=False, compare=False)

    def sigma_of(self, e: ErrorState) -> Vec:
        """Return sigma(x1) of eq. (28)."""
        g = self.gains
        return add(e.f1, g_p(e.x1, g.T_c, g.p1, g.delta, self.xp))

    def sliding(self, t: float, e: ErrorState) -> Vec:
        """Return s of eq. (27)."""
        P, _ = decay_P(t - self.t0, self.gains.T, self.xp)
        return sub(self.sigma_of(e), scale(P, self.sigma0))

    def control(self, t: float, e: ErrorState) -> Tuple[Vec, Vec]:
        """Return (v, s): u = -Delta v is eq. (32) (chain-rule form by default), s eq. (27)."""
        g, xp = self.gains, self.xp
        P, P_dot = decay_P(t - self.t0, g.T, xp)                          # (29), (30)
        g_p1 = g_p(e.x1, g.T_c, g.p1, g.delta, xp)                        # (24)
        s = sub(add(e.f1, g_p1), scale(P, self.sigma0))                   # (27), (28)
        jac = g_p_jacobian(e.x1, g.T_c, g.p1, g.delta, xp)
        if g.variant is Variant.CONSISTENT:
            g_term = matvec(jac, e.f1)                                      # d g / dt
        else:
            g_term = matvec(jac, g_p1)                                      # as printed
        v = add(add(x2_drift_in_x1(e), g_term),
                sub(scale(g.kappa, _sat(s, g.epsilon, xp)), scale(P_dot, self.sigma0)))
        return v, s


# --- GSMC -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class GsmcGains:
    """
    Gains of the classical global sliding mode law.

    c sets the linear surface x1' = -c x1 (time constant 1/c); lam the decay of the global
    term. kappa and epsilon are the GPTSMC's, so all three laws reject the same disturbance
    with the same switching effort. The README explains how c and lam were chosen.
    """

    c: float = described(1.5, 'GSMC surface slope c [1/s]', *GAIN_RANGE)
    lam: float = described(2.5, 'GSMC decay rate of the global term [1/s]', *GAIN_RANGE)
    kappa: float = described(0.2232, 'GSMC switching gain, > 0', *GAIN_RANGE)
    epsilon: float = described(1e-3, 'GSMC boundary layer, > 0', *GAIN_RANGE)

    def __post_init__(self):
        for name in ('c', 'lam', 'kappa', 'epsilon'):
            object.__setattr__(self, name, checks.positive(name, getattr(self, name)))


@dataclass
class Gsmc(_SigmaAnchored):
    """
    Global sliding mode control with a linear surface (Choi et al.; Bartoszewicz).

    sigma_L = x1' + c x1 = f1 + c x1
    s = sigma_L - sigma_L(t0) exp(-lam (t - t0))            so s(t0) = 0
    u = -Delta (df1/dx1 f1 + df1/dx2 f2 + c f1 + lam sigma_L(t0) exp(-lam (t - t0))
                + kappa sat(s))
    giving s' = df1/dx2 B d - kappa sat(s), the same s-dynamics as eq. (37).
    On s = 0 the error obeys x1' = -c x1 + sigma_L(t0) exp(-lam t): exponential, not finite-time.
    """

    gains: GsmcGains = field(default_factory=GsmcGains)
    t0: Optional[float] = None
    sigma0: Vec = ZERO
    xp: type = field(default=FloatMath, repr=False, compare=False)

    def sigma_of(self, e: ErrorState) -> Vec:
        """Return the linear surface sigma_L = f1 + c x1."""
        return add(e.f1, scale(self.gains.c, e.x1))

    def sliding(self, t: float, e: ErrorState) -> Vec:
        """Return s = sigma_L - sigma_L(t0) exp(-lam (t - t0))."""
        decay = self.xp.exp(-self.gains.lam * (t - self.t0))
        return sub(self.sigma_of(e), scale(decay, self.sigma0))

    def control(self, t: float, e: ErrorState) -> Tuple[Vec, Vec]:
        """Return (v, s) with u = -Delta v (eq. 33)."""
        g, xp = self.gains, self.xp
        decay = xp.exp(-g.lam * (t - self.t0))
        s = sub(self.sigma_of(e), scale(decay, self.sigma0))
        v = add(add(x2_drift_in_x1(e), scale(g.c, e.f1)),
                add(scale(g.lam * decay, self.sigma0), scale(g.kappa, _sat(s, g.epsilon, xp))))
        return v, s


# --- GFNTSMC --------------------------------------------------------------------------------

@dataclass(frozen=True)
class GfntsmcGains:
    """
    Gains of the global fast nonsingular terminal sliding mode law.

    1 < gamma2 < 2 keeps the law nonsingular (only |xi'|^(2 - gamma2) appears), gamma1 > gamma2
    makes the surface 'fast' far from the origin. kappa, epsilon as for the GPTSMC.
    """

    k1: float = described(1.0, 'GFNTSMC gain k1, > 0', *GAIN_RANGE)
    k2: float = described(1.0, 'GFNTSMC gain k2, > 0', *GAIN_RANGE)
    gamma1: float = described(2.0, 'GFNTSMC exponent gamma1, > gamma2', 1.0, 10.0)
    gamma2: float = described(1.5, 'GFNTSMC exponent gamma2, 1 < gamma2 < 2', 1.0, 2.0)
    lam: float = described(2.5, 'GFNTSMC decay rate of the global transient phi(t) [1/s]',
                           *GAIN_RANGE)
    kappa: float = described(0.2232, 'GFNTSMC switching gain, > 0', *GAIN_RANGE)
    epsilon: float = described(1e-3, 'GFNTSMC boundary layer, > 0', *GAIN_RANGE)

    def __post_init__(self):
        for name in ('k1', 'k2', 'lam', 'kappa', 'epsilon'):
            object.__setattr__(self, name, checks.positive(name, getattr(self, name)))
        gamma2 = checks.in_open_interval('gamma2', self.gamma2, 1.0, 2.0)
        gamma1 = checks.finite('gamma1', self.gamma1)
        if gamma1 <= gamma2:
            raise ParameterError(f'gamma1 must exceed gamma2: gamma1 = {gamma1:g} <= '
                                 f'gamma2 = {gamma2:g}')
        object.__setattr__(self, 'gamma1', gamma1)
        object.__setattr__(self, 'gamma2', gamma2)


def sig(x: Vec, a: float, xp=FloatMath) -> Vec:
    """Return |x|^a sign(x) componentwise."""
    x0, x1, x2 = x
    return (xp.copysign(xp.power(xp.fabs(x0), a), x0), xp.copysign(xp.power(xp.fabs(x1), a), x1),
            xp.copysign(xp.power(xp.fabs(x2), a), x2))


def abs_pow(x: Vec, a: float, xp=FloatMath) -> Vec:
    """Return |x|^a componentwise (a >= 0)."""
    return xp.power(xp.fabs(x[0]), a), xp.power(xp.fabs(x[1]), a), xp.power(xp.fabs(x[2]), a)


@dataclass
class Gfntsmc(_Law):
    """
    Global fast nonsingular terminal sliding mode control.

    The surface is the fast nonsingular terminal one of Yang and Yang (2011),
    s = xi + k1 sig^gamma1(xi) + k2 sig^gamma2(xi'), applied to xi = x1 - phi(t), where the
    transient phi(t) = (a + b tau) exp(-lam tau), tau = t - t0, a = x1(t0), b = x1'(t0) + lam a,
    starts at phi(t0) = x1(t0) and phi'(t0) = x1'(t0). Hence xi(t0) = xi'(t0) = 0 and s(t0) = 0
    (the global property) with no negative power anywhere, even from a zero-rate start. With
    xi'' = df1/dx1 f1 + df1/dx2 (f2 + B u + B d) - phi'',

    u = -Delta (df1/dx1 f1 + df1/dx2 f2 - phi''
                + sig^(2 - gamma2)(xi') o (1 + k1 gamma1 |xi|^(gamma1 - 1)) / (k2 gamma2)
                + kappa sat(s))

    gives s' = k2 gamma2 |xi'|^(gamma2 - 1) o (df1/dx2 B d - kappa sat(s)).
    """

    gains: GfntsmcGains = field(default_factory=GfntsmcGains)
    t0: Optional[float] = None
    a: Vec = ZERO
    b: Vec = ZERO
    xp: type = field(default=FloatMath, repr=False, compare=False)

    def anchor(self, t0: float, e: ErrorState) -> None:
        """Start the transient at t0 from x1(t0) and x1'(t0), so that s(t0) = 0."""
        self.t0, self.a = t0, e.x1
        self.b = add(e.f1, scale(self.gains.lam, e.x1))

    def transient(self, t: float) -> tuple:
        """Return (phi, phi', phi'') at t."""
        lam, tau, a, b = self.gains.lam, t - self.t0, self.a, self.b
        decay = self.xp.exp(-lam * tau)
        phi = scale(decay, add(a, scale(tau, b)))
        phi_dot = scale(decay, sub(b, scale(lam, add(a, scale(tau, b)))))
        phi_ddot = scale(decay * lam, sub(scale(lam, add(a, scale(tau, b))), scale(2.0, b)))
        return phi, phi_dot, phi_ddot

    def _xi(self, t: float, e: ErrorState) -> tuple:
        phi, phi_dot, phi_ddot = self.transient(t)
        return sub(e.x1, phi), sub(e.f1, phi_dot), phi_ddot

    def _surface(self, xi: Vec, xi_dot: Vec) -> Vec:
        g, xp = self.gains, self.xp
        return add(add(xi, scale(g.k1, sig(xi, g.gamma1, xp))),
                   scale(g.k2, sig(xi_dot, g.gamma2, xp)))

    def sliding(self, t: float, e: ErrorState) -> Vec:
        """Return s = xi + k1 sig^gamma1(xi) + k2 sig^gamma2(xi')."""
        xi, xi_dot, _ = self._xi(t, e)
        return self._surface(xi, xi_dot)

    def control(self, t: float, e: ErrorState) -> Tuple[Vec, Vec]:
        """Return (v, s) with u = -Delta v (eq. 33)."""
        g, xp = self.gains, self.xp
        xi, xi_dot, phi_ddot = self._xi(t, e)
        s = self._surface(xi, xi_dot)
        k = g.k1 * g.gamma1
        x0, x1, x2 = abs_pow(xi, g.gamma1 - 1.0, xp)
        gain = (1.0 + k * x0, 1.0 + k * x1, 1.0 + k * x2)
        terminal = scale(1.0 / (g.k2 * g.gamma2), hadamard(sig(xi_dot, 2.0 - g.gamma2, xp), gain))
        v = add(sub(x2_drift_in_x1(e), phi_ddot),
                add(terminal, scale(g.kappa, _sat(s, g.epsilon, xp))))
        return v, s

    def designed_s_rate(self, t: float, e: ErrorState, params: PlantParams, d: Vec) -> Vec:
        """Return s' = k2 gamma2 |xi'|^(gamma2 - 1) o (eq. 37's right-hand side)."""
        g = self.gains
        _, xi_dot, _ = self._xi(t, e)
        rate = eq37_rate(e, params, d, self.sliding(t, e), g.kappa, g.epsilon, self.xp)
        return hadamard(scale(g.k2 * g.gamma2, abs_pow(xi_dot, g.gamma2 - 1.0, self.xp)), rate)


Gains = Union[GptsmcGains, GsmcGains, GfntsmcGains]
Law = Union[Gptsmc, Gsmc, Gfntsmc]

_LAWS = {ControllerKind.GPTSMC: (Gptsmc, GptsmcGains),
         ControllerKind.GSMC: (Gsmc, GsmcGains),
         ControllerKind.GFNTSMC: (Gfntsmc, GfntsmcGains)}


@dataclass(frozen=True)
class ControllerConfig:
    """The active law and the gains of all three (so a switch needs no new values)."""

    kind: ControllerKind = described(ControllerKind.GPTSMC,
                                     'active law: gptsmc | gsmc | gfntsmc', name='controller')
    gptsmc: GptsmcGains = field(default_factory=GptsmcGains)
    gsmc: GsmcGains = field(default_factory=GsmcGains)
    gfntsmc: GfntsmcGains = field(default_factory=GfntsmcGains)

    def __post_init__(self):
        object.__setattr__(self, 'kind', parse_enum(ControllerKind, 'controller', self.kind))

    def gains(self) -> Gains:
        return getattr(self, self.kind.value)

    def make_law(self, xp=FloatMath) -> Law:
        """Return a fresh, unanchored law of the active kind, on floats or (xp) on a batch."""
        law_type, _ = _LAWS[self.kind]
        return law_type(gains=self.gains(), xp=xp)

    def with_values(self, values: dict) -> 'ControllerConfig':
        """
        Return a copy with flat values {'controller': ..., 'gptsmc.T_c': ...} applied.

        Raises ParameterError (from the gains' checks) naming the offending parameter.
        """
        config = self
        groups = {}
        for name, value in values.items():
            if name == 'controller':
                config = replace(config, kind=parse_enum(ControllerKind, 'controller', value))
                continue
            group, _, key = name.partition('.')
            if group not in ('gptsmc', 'gsmc', 'gfntsmc') or not key:
                raise ParameterError(f'unknown controller parameter {name!r}')
            groups.setdefault(group, {})[key] = value
        for group, changes in groups.items():
            gains = getattr(config, group)
            known = {f.name for f in fields(gains)}
            unknown = sorted(set(changes) - known)
            if unknown:
                raise ParameterError(f'unknown {group} gain(s) {unknown}; known: {sorted(known)}')
            try:
                config = replace(config, **{group: replace(gains, **changes)})
            except ParameterError as error:
                raise ParameterError(f'{group}.{error}') from None
        return config


def flat_values(config: ControllerConfig) -> dict:
    """Return {'controller': 'gptsmc', 'gptsmc.T_c': 4.0, ...}: the inverse of with_values."""
    values = {'controller': config.kind.value}
    for group in ('gptsmc', 'gsmc', 'gfntsmc'):
        gains = getattr(config, group)
        for f in fields(gains):
            value = getattr(gains, f.name)
            values[f'{group}.{f.name}'] = value.value if isinstance(value, enum.Enum) else value
    return values
