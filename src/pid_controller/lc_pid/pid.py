"""Discrete PID controller core (no rclpy), control_toolbox semantics.

The control law (``e = setpoint - measurement``) is

    u = p e + i ∫e dt - d v           (derivative on measurement, the default)
    u = p e + i ∫e dt + d de/dt       (derivative on error)

which with ``p = Kp``, ``i = Ki``, ``d = Kv`` and ``v = x'`` is the paper's
``u = -Kv x' - Kp (x - x_ref) - Ki ∫(x - x_ref) dt``.

Discretisation (one call of :meth:`Pid.update` per sample ``k`` at time ``t_k``, the caller
passes ``dt_k = t_k - t_{k-1}``):

* Integral: zero-order hold of the error over the interval, i.e. the exact integral of the
  sampled-and-held error (left rectangle rule, forward Euler)::

      I_k = I_{k-1} + i * e_{k-1} * dt_k  (+ anti-windup correction, see below)

  so ``I_k = i * sum_{j<k} e_j (t_{j+1} - t_j)`` approximates ``i ∫_{t_0}^{t_k} e dt`` with an
  O(dt) error, and ``u_k`` never depends on ``e_k`` through the integral. The stored
  quantity is the *integral term* ``I`` (already multiplied by ``i``, as control_toolbox's
  ``i_term``), so a live change of ``i`` causes no bump in the command.
  For uniform sampling this is the same sequence control_toolbox produces (it computes the
  command first and then adds ``i * e_k * dt`` for the next step); the one difference is the
  first sample, which we use (see *Priming*) and control_toolbox drops.
* Anti-windup acts on the increment of the interval that follows a saturated sample:

  - ``none``: ``I_k = I_{k-1} + i e_{k-1} dt_k``.
  - ``back_calculation`` (only when ``i != 0``): ``I_k = I_{k-1} + dt_k (i e_{k-1} +
    (u_{k-1} - v_{k-1}) / Tt)`` with ``v`` the unclamped command and ``Tt`` the tracking
    time constant (``tracking_time_constant``; 0 means control_toolbox's default
    ``sqrt(d/i)`` if ``d != 0`` else ``p/i``).
  - ``conditional_integration``: the increment is skipped when the previous sample was
    clamped (``u_{k-1} != v_{k-1}``) and ``e_{k-1} v_{k-1} > 0`` (the error pushes further
    into saturation).
* Derivative: with ``measurement_rate`` ``r_k`` given, the raw derivative is ``D_k = -r_k``
  (on measurement) or ``D_k = (s_k - s_{k-1})/dt_k - r_k`` (on error, ``s`` the setpoint);
  without it a backward difference ``D_k = -(x_k - x_{k-1})/dt_k`` or
  ``(e_k - e_{k-1})/dt_k``. Before a previous sample exists the difference is taken as 0
  (no derivative kick on the first sample).
* Derivative filter (``derivative_filter_time_constant = Tf > 0``): a first-order low-pass
  ``Tf F' + F = D`` discretised exactly for ``D`` held over the interval::

      F_k = F_{k-1} + (1 - exp(-dt_k/Tf)) (D_k - F_{k-1}),   F = 0 after reset,

  unconditionally stable for any ``dt``. The derivative term is ``d * F_k``.
* Integrator dead band (``integrator_dead_band = b > 0``): the increment of an interval is
  skipped when its held error is inside the band, ``|e_{k-1}| < b`` (the integral is held, not
  reset), so the integrator cannot wind up on a small stuck error; a cycle smaller than ``b``
  cannot be sustained by integral action.
* Coulomb friction feed-forward (``friction_feedforward = F̂_c > 0``)::

      u_ff,k = F̂_c sign(r_k)   if |r_k| > feedforward_velocity_dead_zone,   else 0,

  ``r_k`` the measured velocity (``measurement_rate``; without it the backward difference of
  ``x``, 0 on the first sample). Why the velocity and not the error: sliding friction opposes
  the velocity, so only the velocity's sign says which way ``F_c`` acts; ``sign(e)`` pushes
  with ``F̂_c`` while the mass is stuck or moving away from the setpoint (a relay in the
  loop). The dead zone keeps the term off while stuck (creep and measurement noise would make it
  chatter with amplitude ``F̂_c``).
* Command: ``v_k = p e_k + I_k + d F_k (+ u_ff,k)``, ``u_k = clip(v_k, u_clamp_min,
  u_clamp_max)``.

Rules (control_toolbox): ``dt == 0`` returns the last command without changing the state,
except that the very first sample after construction/reset *primes* the controller (stores
``x_0`` and ``s_0`` so that the interval ``[t_0, t_1]`` is integrated and differenced);
``dt < 0`` or a non-finite ``dt`` raises :class:`ValueError`; a non-finite setpoint,
measurement or rate never produces a command: the last good command is returned, the
sample is counted in :attr:`Pid.rejected` / flagged in :attr:`Pid.last_rejected`, and its
``dt`` is carried over to the next good sample so no time is lost from the integral. A sample
whose command would overflow (``v_k`` not finite: huge gains or inputs) is rejected the same
way, without changing the state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["ANTIWINDUP_STRATEGIES", "DERIVATIVE_MODES", "MAX_ABS_INPUT", "REQUIRED_PARAMETERS",
           "STATE_FIELDS", "JointPid", "JointsPid", "Pid", "PidGains"]

ANTIWINDUP_STRATEGIES: tuple[str, ...] = ("none", "back_calculation", "conditional_integration")
DERIVATIVE_MODES: tuple[str, ...] = ("measurement", "error")

#: Names of the entries of :meth:`Pid.get_state`, in order.
STATE_FIELDS: tuple[str, ...] = (
    "integral",  # I, the integral term (already times i)
    "prev_measurement",  # x_{k-1}
    "prev_setpoint",  # s_{k-1}
    "filter",  # F_{k-1}, filtered raw derivative
    "command",  # u_{k-1}, last (clamped) command
    "command_unclamped",  # v_{k-1}
    "pending_dt",  # time of rejected samples not yet integrated
    "primed",  # 1.0 once a previous sample exists
)


def _real(name: str, value: object) -> float:
    """``value`` as a float if it is a real number (not a bool, string, list or map)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        text = repr(value)
        raise ValueError(f"{name} must be a number, got {name}="
                         f"{text if len(text) <= 60 else text[:57] + '...'}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name} must be finite, got an integer of {value.bit_length()} "
                         "bits") from None


def _finite_nonneg(name: str, value: object) -> float:
    v = _real(name, value)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be finite and >= 0, got {name}={v!r}")
    return v


@dataclass(frozen=True)
class PidGains:
    """PID gains and options (control_toolbox names), validated on construction.

    Parameters
    ----------
    p, i, d : float
        Proportional [N/m], integral [N/(m s)] and derivative [N s/m] gains, finite, >= 0.
    u_clamp_min, u_clamp_max : float
        Command limits; ``u_clamp_min < u_clamp_max``; ``-inf``/``inf`` mean unlimited.
    antiwindup_strategy : {"none", "back_calculation", "conditional_integration"}
    tracking_time_constant : float
        Back-calculation tracking time constant ``Tt`` [s], >= 0; 0 selects the
        control_toolbox default (``sqrt(d/i)`` if ``d != 0`` else ``p/i``).
    derivative_on : {"measurement", "error"}
    derivative_filter_time_constant : float
        First-order derivative filter ``Tf`` [s], >= 0; 0 disables the filter.
    integrator_dead_band : float
        Half-width ``b`` of the error band inside which the integral is held [m or rad], >= 0;
        0 (the default) integrates every error.
    friction_feedforward : float
        Coulomb friction estimate ``F̂_c`` fed forward as ``F̂_c sign(v)`` [N or N m], >= 0;
        0 (the default) disables it.
    feedforward_velocity_dead_zone : float
        Speed below which the feed-forward is off [m/s or rad/s], >= 0.

    Raises
    ------
    ValueError
        Naming the parameter and the bad value.

    Examples
    --------
    >>> PidGains(p=3.0, i=4.0, d=6.0).antiwindup_strategy
    'none'
    """

    p: float
    i: float
    d: float
    u_clamp_min: float = -math.inf
    u_clamp_max: float = math.inf
    antiwindup_strategy: Literal["none", "back_calculation", "conditional_integration"] = "none"
    tracking_time_constant: float = 0.0
    derivative_on: Literal["measurement", "error"] = "measurement"
    derivative_filter_time_constant: float = 0.0
    integrator_dead_band: float = 0.0
    friction_feedforward: float = 0.0
    feedforward_velocity_dead_zone: float = 0.0

    def __post_init__(self) -> None:
        for name in ("p", "i", "d", "tracking_time_constant", "derivative_filter_time_constant",
                     "integrator_dead_band", "friction_feedforward",
                     "feedforward_velocity_dead_zone"):
            object.__setattr__(self, name, _finite_nonneg(name, getattr(self, name)))
        lo = _real("u_clamp_min", self.u_clamp_min)
        hi = _real("u_clamp_max", self.u_clamp_max)
        if math.isnan(lo) or lo == math.inf:
            raise ValueError(f"u_clamp_min must be < inf and not NaN, got u_clamp_min={lo}")
        if math.isnan(hi) or hi == -math.inf:
            raise ValueError(f"u_clamp_max must be > -inf and not NaN, got u_clamp_max={hi}")
        if not lo < hi:
            raise ValueError(
                f"u_clamp_min must be < u_clamp_max, got u_clamp_min={lo}, u_clamp_max={hi}"
            )
        object.__setattr__(self, "u_clamp_min", lo)
        object.__setattr__(self, "u_clamp_max", hi)
        if not isinstance(self.antiwindup_strategy, str) or (
            self.antiwindup_strategy not in ANTIWINDUP_STRATEGIES
        ):
            raise ValueError(
                f"antiwindup_strategy must be one of {ANTIWINDUP_STRATEGIES}, "
                f"got antiwindup_strategy={self.antiwindup_strategy!r}"
            )
        if not isinstance(self.derivative_on, str) or self.derivative_on not in DERIVATIVE_MODES:
            raise ValueError(
                f"derivative_on must be one of {DERIVATIVE_MODES}, "
                f"got derivative_on={self.derivative_on!r}"
            )
        if (
            self.antiwindup_strategy == "back_calculation"
            and self.i > 0.0
            and self.effective_tracking_time_constant <= 0.0
        ):
            raise ValueError(
                "tracking_time_constant must be > 0 for back_calculation when p = d = 0, "
                f"got tracking_time_constant={self.tracking_time_constant}"
            )

    @property
    def effective_tracking_time_constant(self) -> float:
        """``Tt`` actually used by back-calculation [s] (``inf`` when ``i == 0``)."""
        if self.tracking_time_constant > 0.0:
            return self.tracking_time_constant
        if self.i == 0.0:
            return math.inf
        if self.d != 0.0:
            return math.sqrt(self.d / self.i)
        return self.p / self.i

    @property
    def switching_terms(self) -> tuple[str, ...]:
        """The terms set here that switch on the error or the velocity, which a linear PID
        has not: ``integrator_dead_band``, ``friction_feedforward`` (empty by default)."""
        return tuple(k for k in ("integrator_dead_band", "friction_feedforward")
                     if getattr(self, k) > 0.0)


class Pid:
    """Discrete PID controller; see the module docstring for the exact discretisation.

    Parameters
    ----------
    gains : PidGains

    Attributes
    ----------
    rejected : int
        Number of samples ignored because an input was non-finite or the command they would
        give overflowed (the state is then unchanged and the last command returned).
    last_rejected : bool
        Whether the most recent call ignored its sample.

    Examples
    --------
    >>> pid = Pid(PidGains(p=3.0, i=4.0, d=6.0))
    >>> pid.update(1.0, 0.0, 0.0, measurement_rate=0.0)   # dt_0 = 0 primes, returns 0
    0.0
    >>> round(pid.update(1.0, 0.0, 0.01, measurement_rate=0.0), 6)   # 3*1 + 4*1*0.01
    3.04
    """

    def __init__(self, gains: PidGains) -> None:
        if not isinstance(gains, PidGains):
            raise ValueError(f"gains must be a PidGains, got gains={gains!r}")
        self._gains = gains
        self.rejected = 0
        self.last_rejected = False
        self.reset()

    @property
    def gains(self) -> PidGains:
        """The gains in use (swap them whole with :meth:`set_gains`)."""
        return self._gains

    def set_gains(self, gains: PidGains) -> None:
        """Replace all gains at once, between two updates; the state is kept.

        Raises
        ------
        ValueError
            If ``gains`` is not a :class:`PidGains`.
        """
        if not isinstance(gains, PidGains):
            raise ValueError(f"gains must be a PidGains, got gains={gains!r}")
        self._gains = gains

    def reset(self) -> None:
        """Clear the integral, the derivative memory, the filter and the last command."""
        self._integral = 0.0
        self._prev_x = 0.0
        self._prev_sp = 0.0
        self._filter = 0.0
        self._u = 0.0
        self._v = 0.0
        self._pending_dt = 0.0
        self._primed = False

    @property
    def command(self) -> float:
        """The last command returned [N]."""
        return self._u

    @property
    def integral(self) -> float:
        """The integral term ``I`` (already multiplied by ``i``) [N]."""
        return self._integral

    def get_state(self) -> NDArray[np.float64]:
        """Every internal state as a flat copy, in the order of :data:`STATE_FIELDS`."""
        return np.array(
            [
                self._integral,
                self._prev_x,
                self._prev_sp,
                self._filter,
                self._u,
                self._v,
                self._pending_dt,
                1.0 if self._primed else 0.0,
            ],
            dtype=np.float64,
        )

    def set_state(self, s: NDArray[np.float64]) -> None:
        """Restore a state from :meth:`get_state` exactly.

        Raises
        ------
        ValueError
            If ``s`` does not have ``len(STATE_FIELDS)`` finite entries.
        """
        a = np.asarray(s, dtype=np.float64).reshape(-1)
        if a.shape != (len(STATE_FIELDS),) or not np.all(np.isfinite(a)):
            raise ValueError(
                f"s must hold {len(STATE_FIELDS)} finite values {STATE_FIELDS}, got s={s!r}"
            )
        (
            self._integral,
            self._prev_x,
            self._prev_sp,
            self._filter,
            self._u,
            self._v,
            self._pending_dt,
            primed,
        ) = (float(v) for v in a)
        self._primed = primed != 0.0

    def update(
        self,
        setpoint: float,
        measurement: float,
        dt: float,
        measurement_rate: float | None = None,
    ) -> float:
        """Advance the controller by one sample and return the command.

        Parameters
        ----------
        setpoint : float
            Reference ``s_k`` [m].
        measurement : float
            Measured position ``x_k`` [m].
        dt : float
            Time since the previous call ``t_k - t_{k-1}`` [s], >= 0 (0 on the first call).
        measurement_rate : float, optional
            Measured velocity ``x'_k`` [m/s]; when given the derivative uses it directly.

        Returns
        -------
        float
            The clamped command ``u_k`` [N] (the last command if ``dt == 0`` or an input is
            non-finite).

        Raises
        ------
        ValueError
            If ``dt`` is negative or not finite.
        """
        dt = float(dt)
        if not math.isfinite(dt) or dt < 0.0:
            raise ValueError(f"dt must be finite and >= 0, got dt={dt}")
        sp = float(setpoint)
        x = float(measurement)
        rate = None if measurement_rate is None else float(measurement_rate)
        if not (math.isfinite(sp) and math.isfinite(x) and (rate is None or math.isfinite(rate))):
            self.rejected += 1
            self.last_rejected = True
            if self._primed:
                self._pending_dt += dt  # the next good sample integrates this time too
            return self._u
        self.last_rejected = False
        if not self._primed:
            # First sample: remember it; with dt > 0 there is no earlier sample to use.
            self._primed = True
            self._prev_x, self._prev_sp = x, sp
            self._pending_dt = 0.0
            if dt == 0.0:
                return self._u
            return self._compute(sp, x, dt, rate, first=True)
        if dt == 0.0:
            return self._u
        dt += self._pending_dt
        self._pending_dt = 0.0
        return self._compute(sp, x, dt, rate, first=False)

    def _compute(self, sp: float, x: float, dt: float, rate: float | None, first: bool) -> float:
        g = self._gains
        e = sp - x
        prev_e = self._prev_sp - self._prev_x
        integral = self._integral
        if not first and g.i != 0.0 and not abs(prev_e) < g.integrator_dead_band:
            # Integral over [t_{k-1}, t_k] of the held error e_{k-1}, with anti-windup.
            inc = g.i * prev_e * dt
            if g.antiwindup_strategy == "back_calculation":
                inc += dt * (self._u - self._v) / g.effective_tracking_time_constant
            elif g.antiwindup_strategy == "conditional_integration":
                if self._u != self._v and prev_e * self._v > 0.0:
                    inc = 0.0
            integral += inc
        # Raw derivative of the term that d multiplies (sign included).
        if g.derivative_on == "measurement":
            if rate is not None:
                raw = -rate
            else:
                raw = 0.0 if first else -(x - self._prev_x) / dt
        else:
            ds = 0.0 if first else (sp - self._prev_sp) / dt
            if rate is not None:
                raw = ds - rate
            else:
                raw = 0.0 if first else (e - prev_e) / dt
        tf = g.derivative_filter_time_constant
        filt = self._filter - math.expm1(-dt / tf) * (raw - self._filter) if tf > 0.0 else raw
        v = g.p * e + integral + g.d * filt
        if g.friction_feedforward > 0.0:  # skipped at 0: the default stays bit-identical
            speed = rate if rate is not None else (0.0 if first else (x - self._prev_x) / dt)
            if abs(speed) > g.feedforward_velocity_dead_zone:
                v += math.copysign(g.friction_feedforward, speed)
        if not math.isfinite(v):
            # Overflow (huge gains or inputs): keep the state, answer with the last command.
            self.rejected += 1
            self.last_rejected = True
            return self._u
        self._integral, self._filter = integral, filt
        u = min(max(v, g.u_clamp_min), g.u_clamp_max)
        self._prev_x, self._prev_sp = x, sp
        self._u, self._v = u, v
        return u


#: Largest position, velocity or setpoint magnitude taken [m, m/s]; larger ones are treated as
#: corrupt, like non-finite ones (the command is held).
MAX_ABS_INPUT = 1e12
#: Parameters a PID node must be given (per joint: its own or the shared one): a controller with
#: a default gain of 0 or a setpoint of 0 it was never told is refused, not run.
REQUIRED_PARAMETERS: tuple[str, ...] = ("p", "i", "d", "setpoint")


class JointPid:
    """One :class:`Pid` update per stamped joint sample, as the ``pid`` node runs it.

    The joint is picked by name from each sample; ``dt = (ns_k - ns_{k-1}) * 1e-9`` from the
    integer-ns stamps (``dt_0 = 0``); the sample's velocity is the measurement rate.

    Bad samples are never integrated, each with a notice: without our joint, or with position
    and velocity arrays not as long as the names -> ignored (None, no command); a non-finite
    position or velocity, or one beyond :data:`MAX_ABS_INPUT` -> the last command is held (the
    :class:`Pid` rejects it and carries its ``dt`` over); a duplicate stamp -> ``dt = 0``, the
    last command, state unchanged. A stamp that goes backwards resets the controller (a
    restarted plant) and primes it with that sample; if the next sample continues the old
    timeline instead, the backwards one was a stray message and the state from before it is
    restored (so a stray old stamp costs one answer, which a lock-step plant ignores, and never
    integrates the gap back to the old timeline).

    Parameters
    ----------
    pid : Pid
        The controller (its gains may be swapped between samples).
    joint : str
        Joint name to control.
    setpoint : float
        Initial position setpoint [m]; change it with :meth:`set_setpoint`.

    Attributes
    ----------
    notices : list of str
        Warnings about ignored samples or resets since the caller last cleared it.

    Examples
    --------
    >>> jp = JointPid(Pid(PidGains(p=2.0, i=0.0, d=0.0)), "j", setpoint=1.0)
    >>> jp.update(0, ("x", "j"), (5.0, 0.25), (0.0, 0.0))   # dt_0 = 0 primes
    0.0
    >>> jp.update(5_000_000, ("x", "j"), (5.0, 0.25), (0.0, 0.0))  # 2 * (1 - 0.25)
    1.5
    >>> jp.update(10_000_000, ("x",), (5.0,), (0.0,)), jp.notices
    (None, ["joint_states without joint 'j': ignored"])
    """

    def __init__(self, pid: Pid, joint: str, setpoint: float = 0.0) -> None:
        self.pid = pid
        self.setpoint = setpoint
        self.notices: list[str] = []
        self._joint = joint
        self._names: tuple[str, ...] | None = None
        self._idx = -1
        self._prev_ns: int | None = None
        self._before_reset: tuple[NDArray[np.float64], int] | None = None

    @property
    def joint(self) -> str:
        """The joint controlled; assigning a new name takes effect with the next sample."""
        return self._joint

    @joint.setter
    def joint(self, name: str) -> None:
        self._joint, self._names, self._idx = name, None, -1

    def set_setpoint(self, value: float) -> bool:
        """Take a new setpoint (the ``reference`` topic); a non-finite or huge one is ignored.

        Returns whether it was taken (if not, a notice says why).
        """
        v = float(value)
        if not math.isfinite(v):
            self.notices.append(f"non-finite reference {v!r} ignored")
            return False
        if abs(v) > MAX_ABS_INPUT:
            self.notices.append(f"reference {v!r} beyond +-{MAX_ABS_INPUT:g} ignored")
            return False
        self.setpoint = v
        return True

    def update(self, ns: int, names: tuple[str, ...], position: Sequence[float],
               velocity: Sequence[float]) -> float | None:
        """The command for the sample stamped ``ns``, or None if the sample is ignored."""
        if names != self._names:  # cache the index: the name list rarely changes
            self._names = names
            self._idx = names.index(self._joint) if self._joint in names else -1
        i = self._idx
        if i < 0:
            self.notices.append(f"joint_states without joint {self._joint!r}: ignored")
            return None
        n = len(names)
        if len(position) != n or len(velocity) != n:
            self.notices.append(f"joint_states with {n} names, {len(position)} positions and "
                                f"{len(velocity)} velocities: ignored")
            return None
        prev = self._prev_ns
        saved = self._before_reset
        if saved is not None:
            self._before_reset = None
            if ns > saved[1]:  # the old timeline goes on: the backwards sample was a stray
                self.notices.append("joint_states stamp back on the old timeline: controller "
                                    "state from before the stray sample restored")
                self.pid.set_state(saved[0])
                prev = saved[1]
        dt = 0.0 if prev is None else (ns - prev) * 1e-9
        if dt < 0.0:
            self.notices.append("joint_states stamp went backwards: controller reset")
            assert prev is not None
            self._before_reset = (self.pid.get_state(), prev)
            self.pid.reset()
            dt = 0.0
        self._prev_ns = ns
        x, r = position[i], velocity[i]
        if not (abs(x) <= MAX_ABS_INPUT and abs(r) <= MAX_ABS_INPUT):  # NaN fails too
            self.notices.append(f"joint_states position {x!r} / velocity {r!r} of joint "
                                f"{self._joint!r} not finite or beyond {MAX_ABS_INPUT:g}: "
                                "command held")
            x = math.nan  # the Pid's rejection path: last command, dt carried over
        u = self.pid.update(self.setpoint, x, dt, measurement_rate=r)
        if self.pid.last_rejected and x == x:
            self.notices.append(f"PID command of joint {self._joint!r} overflowed: last command "
                                "held")
        return u


class JointsPid:
    """Several :class:`JointPid` loops fed by one JointState: one command per joint, together.

    Each joint is its own loop (its own :class:`Pid`, gains and setpoint); they share the stamps
    of the samples. A sample that lacks one of the joints, or whose position and velocity arrays
    are not as long as its names, is ignored whole (None: no command, no loop integrates it), so
    the joints never drift apart in time; otherwise every loop takes the sample exactly as a lone
    :class:`JointPid` would (stamps, stray-stamp restore, held commands), so one joint's loop is
    bit for bit the single-joint one.

    Parameters
    ----------
    loops : sequence of JointPid
        One per joint, distinct joints, in command order.

    Attributes
    ----------
    notices : list of str
        Warnings since the caller last cleared it (each text once per sample).

    Raises
    ------
    ValueError
        If ``loops`` is empty or repeats a joint.

    Examples
    --------
    >>> g = PidGains(p=2.0, i=0.0, d=0.0)
    >>> arm = JointsPid([JointPid(Pid(g), "a", 1.0), JointPid(Pid(g), "b", -1.0)])
    >>> arm.update(0, ("b", "a"), (0.0, 0.5), (0.0, 0.0))   # dt_0 = 0 primes both
    [0.0, 0.0]
    >>> arm.update(5_000_000, ("b", "a"), (0.0, 0.5), (0.0, 0.0))  # 2 (1 - 0.5), 2 (-1 - 0)
    [1.0, -2.0]
    >>> arm.update(10_000_000, ("a",), (0.5,), (0.0,)), arm.notices
    (None, ["joint_states without joint 'b': ignored"])
    """

    def __init__(self, loops: Sequence[JointPid]) -> None:
        self.loops = list(loops)
        joints = [loop.joint for loop in self.loops]
        if not joints or len(set(joints)) != len(joints):
            raise ValueError(f"loops must control distinct joints, got joints={joints!r}")
        self.notices: list[str] = []
        self._names: tuple[str, ...] | None = None
        self._missing: str | None = None

    @property
    def joints(self) -> list[str]:
        """The joints, in command order."""
        return [loop.joint for loop in self.loops]

    def update(self, ns: int, names: tuple[str, ...], position: Sequence[float],
               velocity: Sequence[float]) -> list[float] | None:
        """Every joint's command for the sample stamped ``ns``, or None if it is ignored."""
        if names != self._names:  # cache the check: the name list rarely changes
            self._names = names
            self._missing = next((j for j in self.joints if j not in names), None)
        if self._missing is not None:
            self.notices.append(f"joint_states without joint {self._missing!r}: ignored")
            return None
        n = len(names)
        if len(position) != n or len(velocity) != n:
            self.notices.append(f"joint_states with {n} names, {len(position)} positions and "
                                f"{len(velocity)} velocities: ignored")
            return None
        out = []
        for loop in self.loops:
            out.append(loop.update(ns, names, position, velocity))
            if loop.notices:
                for text in loop.notices:
                    if text not in self.notices:  # a stamp notice comes from every loop
                        self.notices.append(text)
                loop.notices.clear()
        return out  # type: ignore[return-value]  # names and lengths checked: never None
