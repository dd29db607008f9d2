"""The linear part of the loop as the friction element sees it (python-control transfer functions).

Mass + PID (continuous)
-----------------------
With ``m x'' = u - F`` and the PID ``u = p e + i ∫e - d x'`` (``e = r - x``; derivative on
measurement, or on error, which is the same for a constant setpoint), the deviation from the
setpoint obeys ``(m s² + d s + p + i/s) X = -F``. Closing the loop as ``F = N X`` gives
``1 + G_x(s) N = 0`` with

    G_x(s) = s / (m s³ + d s² + p s + i)           (position input, X = -G_x F)
    G_v(s) = s G_x(s) = s² / (m s³ + d s² + p s + i)   (velocity input, V = -G_v F).

A derivative filter ``Tf`` (``d s/(Tf s + 1)``) is included when the scenario sets one, except
when the PID differentiates the measured velocity directly, as the simulation does (then the
filter acts on ``v``, which is the same transfer function). Clamps and anti-windup are
nonlinear and ignored (documented limitation: they matter only when the command saturates).

Sampled controller
------------------
``sampled=True`` models what :mod:`lc_monitor.simulate` runs: ``x_k, v_k`` sampled every ``T``, the
PID of :mod:`lc_pid.pid` (integral ``I_k = I_{k-1} + i e_{k-1} T``, derivative ``-d v_k``
or its exactly discretised filter), the command held over ``[t_k, t_k+T)``; the friction force is
approximated as held over the same interval (the DF sees it at the samples). The plant
``1/(m s²)`` with input ``u - F`` is discretised exactly (ZOH) and ``G`` is evaluated at
``z = e^{jwT}``; it tends to the continuous ``G`` as ``wT -> 0``.

Textbook LTI plant
------------------
A scenario with ``lcsim.linear_plant: {num, den}`` poses ``y = H(s) u`` with the element
``u = -f(y)`` in the feedback path: ``G = H``, input ``"position"`` (the element is driven by y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

import control as ct
import numpy as np
from numpy.typing import ArrayLike, NDArray

from lc_monitor.describing import Input, check_input

_SUPERSCRIPT = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")


def format_polynomial(coefficients: ArrayLike, var: str = "s", digits: int = 4) -> str:
    """A polynomial written out, highest power first (``s³ + 2s² + 2s + 1``).

    Zero terms are left out, unit coefficients are implicit (``s``, ``-s²``) and the powers are
    superscripts, as a control engineer writes a transfer function by hand.

    Parameters
    ----------
    coefficients
        Highest power first (numpy's ``polyval`` order).
    var
        The variable (``"s"`` or ``"z"``).
    digits
        Significant digits of each coefficient.

    Returns
    -------
    str
        ``"0"`` for the zero polynomial.

    Raises
    ------
    ValueError
        On a non-finite coefficient.

    Examples
    --------
    >>> format_polynomial([1.0, 2.0, 2.0, 1.0])
    's³ + 2s² + 2s + 1'
    >>> format_polynomial([-1.0, 0.0, 0.5], var="z")
    '-z² + 0.5'
    """
    c = np.atleast_1d(np.asarray(coefficients, dtype=float))
    if not np.all(np.isfinite(c)):
        raise ValueError(f"polynomial coefficients must be finite, got {list(c)}")
    terms: list[tuple[bool, str]] = []  # (negative, magnitude text)
    for k, a in enumerate(c):
        power = c.size - 1 - k
        if a == 0.0:
            continue
        mag = f"{abs(a):.{digits}g}"
        if power == 0:
            body = mag
        else:
            body = ("" if mag == "1" else mag) + var + ("" if power == 1 else
                                                         str(power).translate(_SUPERSCRIPT))
        terms.append((a < 0, body))
    if not terms:
        return "0"
    out = ("-" if terms[0][0] else "") + terms[0][1]
    for neg, body in terms[1:]:
        out += (" - " if neg else " + ") + body
    return out


def format_transfer_function(num: ArrayLike, den: ArrayLike, var: str = "s",
                             digits: int = 4) -> str:
    """``num / den`` as polynomials (``8 / (s³ + 2s² + 2s + 1)``), brackets only where needed.

    Examples
    --------
    >>> format_transfer_function([8.0], [1.0, 2.0, 2.0, 1.0])
    '8 / (s³ + 2s² + 2s + 1)'
    >>> format_transfer_function([1.0, 0.0], [2.0])
    's / 2'
    """
    def wrap(text: str) -> str:
        return f"({text})" if (" + " in text or " - " in text) else text

    n = format_polynomial(np.trim_zeros(np.asarray(num, float), "f") if np.any(num) else [0.0],
                          var, digits)
    d = format_polynomial(np.trim_zeros(np.asarray(den, float), "f"), var, digits)
    if d == "1":
        return n
    return f"{wrap(n)} / {wrap(d)}"


@dataclass(frozen=True)
class LoopModel:
    """``G(jw)`` seen by the nonlinear element: ``1 + G N = 0`` on a limit cycle.

    Attributes
    ----------
    input
        ``"position"`` or ``"velocity"``: the element's input variable.
    num, den
        Polynomial coefficients (highest power first) in ``s`` (continuous) or ``z`` (sampled).
    dt
        Sampling period [s] of a sampled model, ``None`` for continuous.
    label
        Human-readable description (for reports and plots).
    """

    input: str
    num: tuple[float, ...]
    den: tuple[float, ...]
    dt: float | None = None
    label: str = ""
    ss: tuple[Any, ...] | None = field(default=None, repr=False, compare=False)
    """Optional ``(A, B, C)`` with ``G = -C (zI - A)^-1 B``: evaluated this way (well
    conditioned for small ``T``, where the z-polynomials are not)."""
    _num: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _den: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        num = np.trim_zeros(np.asarray(self.num, float), "f")
        den = np.trim_zeros(np.asarray(self.den, float), "f")
        if den.size == 0 or not np.all(np.isfinite(den)) or not np.all(np.isfinite(num)):
            raise ValueError(f"transfer function needs a finite, nonzero denominator, got "
                             f"num={list(self.num)}, den={list(self.den)}")
        if num.size == 0:
            num = np.zeros(1)
        if self.dt is not None and not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be finite and > 0, got dt={self.dt!r}")
        object.__setattr__(self, "_num", num)
        object.__setattr__(self, "_den", den)

    @property
    def tf(self) -> ct.TransferFunction:
        """The python-control transfer function (``dt`` set for a sampled model)."""
        if self.dt is None:
            return ct.tf(self._num, self._den)
        return ct.tf(self._num, self._den, self.dt)

    def _var(self, omega: NDArray[np.float64]) -> NDArray[np.complex128]:
        # omega is float64, so both branches are complex128
        return cast(NDArray[np.complex128],
                    1j * omega if self.dt is None else np.exp(1j * omega * self.dt))

    def __call__(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """``G`` at ``s = jw`` (or ``z = e^{jwT}``), vectorised over ``omega`` [rad/s]."""
        w = np.asarray(omega, dtype=float)
        s = self._var(w)
        if self.ss is not None:
            return self._ss_eval(s, 1)
        return np.polyval(self._num, s) / np.polyval(self._den, s)

    def _ss_eval(self, z: NDArray[np.complex128], power: int) -> NDArray[np.complex128]:
        assert self.ss is not None  # callers evaluate this way only when ss is set
        A, B, C = self.ss
        n = A.shape[0]
        zf = np.atleast_1d(z).ravel()
        M = zf[:, None, None] * np.eye(n)[None] - A[None]
        r = np.broadcast_to(B, (zf.size, n, 1)).astype(complex)
        for _ in range(power):
            r = np.linalg.solve(M, r)
        out = -(C[None] @ r)[:, 0, 0] * (1.0 if power == 1 else -1.0)
        return out.reshape(np.shape(z))

    def derivative(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """``dG/dw`` (exact, from the polynomial derivatives)."""
        w = np.asarray(omega, dtype=float)
        s = self._var(w)
        if self.ss is not None:
            assert self.dt is not None  # ss is set only for sampled models
            # G = -C (zI-A)^-1 B  =>  dG/dz = C (zI-A)^-2 B ; dz/dw = j T z
            return self._ss_eval(s, 2) * (1j * self.dt * s)
        n, d = np.polyval(self._num, s), np.polyval(self._den, s)
        dn, dd = np.polyval(np.polyder(self._num), s), np.polyval(np.polyder(self._den), s)
        ds_dw = 1j if self.dt is None else 1j * self.dt * s
        # real coefficients evaluated at complex128 points: complex128
        return cast(NDArray[np.complex128], (dn * d - n * dd) / (d * d) * ds_dw)

    @property
    def formula(self) -> str:
        """``G_x(s) = s / (s³ + 6s² + 3s + 4)``: the name and the polynomials of the model."""
        var = "s" if self.dt is None else "z"
        name = "H" if self.label.startswith("H(") else \
            ("G_x" if self.input == "position" else "G_v")
        return f"{name}({var}) = {format_transfer_function(self._num, self._den, var)}"

    @property
    def nyquist_omega(self) -> float:
        """Nyquist frequency ``pi/T`` of a sampled model (``inf`` when continuous)."""
        return math.inf if self.dt is None else math.pi / self.dt

    def to_dict(self) -> dict[str, Any]:
        """Plain-data description (JSON-serialisable)."""
        return {"input": self.input, "num": list(self.num), "den": list(self.den),
                "dt": self.dt, "label": self.label}


def _pid_controller_poly(p: float, i: float, d: float, tf_: float):
    """PID ``C(s) = p + i/s + d s/(Tf s + 1)`` as (numerator, denominator) polynomials."""
    P = np.polynomial.Polynomial
    s = P([0.0, 1.0])
    filt = P([1.0]) if tf_ <= 0 else P([1.0, tf_])
    cn = p * s * filt + i * filt + d * s * s
    cd = s * filt
    return cn, cd


def pid_loop(mass: float, p: float, i: float, d: float, *, input: Input = "position",
             derivative_filter: float = 0.0) -> LoopModel:
    """Continuous ``G_x`` or ``G_v`` of the mass + PID loop.

    Parameters
    ----------
    mass
        Mass ``m`` [kg], > 0.
    p, i, d
        PID gains (``N/m``, ``N/(m s)``, ``N s/m``), >= 0.
    input
        ``"position"`` (``G_x = s/(m s³ + d s² + p s + i)``) or ``"velocity"`` (``G_v = s G_x``).
    derivative_filter
        Derivative filter time constant ``Tf`` [s] (0: none).

    Returns
    -------
    LoopModel

    Raises
    ------
    ValueError
        On a non-positive mass, negative gains or an unknown input.

    Examples
    --------
    >>> g = pid_loop(1.0, 3.0, 4.0, 6.0)
    >>> [float(c) for c in g.den]
    [1.0, 6.0, 3.0, 4.0]
    """
    check_input(input)
    if not (math.isfinite(mass) and mass > 0):
        raise ValueError(f"mass must be finite and > 0, got mass={mass!r}")
    for name, val in (("p", p), ("i", i), ("d", d), ("derivative_filter", derivative_filter)):
        if not (math.isfinite(val) and val >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {name}={val!r}")
    cn, cd = _pid_controller_poly(p, i, d, derivative_filter)
    P = np.polynomial.Polynomial
    s = P([0.0, 1.0])
    den = mass * s * s * cd + cn
    num = cd * (s if input == "velocity" else P([1.0]))
    # Cancel a common factor s when i = 0 (then cd and cn share the root s = 0).
    numc, denc = num.coef[::-1], den.coef[::-1]
    numc, denc = _cancel_common_zero_roots(numc, denc)
    lead = denc[0]
    label = (f"G_{'x' if input == 'position' else 'v'}(s), m={mass:g}, p={p:g}, i={i:g}, d={d:g}"
             + (f", Tf={derivative_filter:g}" if derivative_filter > 0 else ""))
    return LoopModel(input=input, num=tuple(numc / lead), den=tuple(denc / lead), label=label)


def pid_open_loop(mass: float, p: float, i: float, d: float, *,
                  derivative_filter: float = 0.0) -> ct.TransferFunction:
    """The linear loop's open-loop ``L(s) = C(s) / (m s²)`` (friction left out), for margins.

    ``C(s) = p + i/s + d s/(Tf s + 1)``; its gain crossover and phase margin are those of the
    mass + PID loop without friction (``control.margin(L)``).

    Examples
    --------
    >>> gm, pm, wg, wc = ct.margin(pid_open_loop(1.0, 3.0, 4.0, 6.0))
    >>> round(float(wc), 3)   # |L(j wc)| = 1
    5.907
    """
    cn, cd = _pid_controller_poly(p, i, d, derivative_filter)
    P = np.polynomial.Polynomial
    den = mass * P([0.0, 0.0, 1.0]) * cd
    num, dn = _cancel_common_zero_roots(cn.coef[::-1], den.coef[::-1])
    return ct.tf(num, dn)


def pid_setpoint_response(mass: float, p: float, i: float, d: float, *,
                          derivative_on: str = "measurement",
                          derivative_filter: float = 0.0) -> ct.TransferFunction:
    """``X(s)/R(s)`` of the mass + PID loop without friction (the linear step response).

    Derivative on measurement feeds the setpoint through ``p + i/s`` only; on error through
    the whole ``C(s)``. The loop's poles are ``1 + L = 0`` either way.
    """
    cn, cd = _pid_controller_poly(p, i, d, derivative_filter)
    P = np.polynomial.Polynomial
    if derivative_on == "error":
        ref = cn
    else:
        ref = p * P([0.0, 1.0]) + P([i])
        if derivative_filter > 0:
            ref = ref * P([1.0, derivative_filter])
    den = mass * P([0.0, 0.0, 1.0]) * cd + cn
    num, dn = _cancel_common_zero_roots(ref.coef[::-1], den.coef[::-1])
    return ct.tf(num, dn)


def _cancel_common_zero_roots(num: NDArray[np.float64], den: NDArray[np.float64]):
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    while num.size > 1 and den.size > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num, den = num[:-1], den[:-1]
    return num, den


def sampled_pid_loop(mass: float, p: float, i: float, d: float, control_period: float, *,
                     input: Input = "position", derivative_filter: float = 0.0) -> LoopModel:
    """Sampled ``G_x(z)`` / ``G_v(z)``: ZOH plant, the discrete PID of :mod:`lc_pid.pid`.

    The state is ``(x_k, v_k, I_k, F_k)`` (``F_k`` the derivative filter state, present when
    ``derivative_filter > 0``), with ``I_{k+1} = I_k - i T x_k`` (the integral of the held error,
    left rectangle), ``u_k = -p x_k + I_k - d D_k`` (``D_k = v_k`` or its filtered value) and the
    exact ZOH discretisation of ``1/(m s²)`` for the input ``u_k - F_k``.

    Returns
    -------
    LoopModel
        With ``dt = control_period``; ``X(z) = -G(z) F(z)``.

    Raises
    ------
    ValueError
        On invalid parameters.
    """
    check_input(input)
    pid_loop(mass, p, i, d, input=input, derivative_filter=derivative_filter)  # validates
    T = float(control_period)
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"control_period must be finite and > 0, got control_period={T!r}")
    m = mass
    # States: x, v, I, (Fd). Input: the friction force f (enters as -f).
    if derivative_filter > 0:
        a = 1.0 - math.exp(-T / derivative_filter)
        # Fd_k = Fd_{k-1} + a (v_k - Fd_{k-1}) is computed at sample k from v_k; keep the state
        # Fd_{k-1} and form D_k = (1-a) Fd_{k-1} + a v_k.
        # u_k = -p x_k + I_k - d ((1-a) q_k + a v_k), q_{k+1} = D_k
        ux = np.array([-p, -d * a, 1.0, -d * (1 - a)])
        A = np.zeros((4, 4))
        A[0] = [1.0, T, 0.0, 0.0]
        A[1] = [0.0, 1.0, 0.0, 0.0]
        A[0] += (T * T / (2 * m)) * ux
        A[1] += (T / m) * ux
        A[2] = [-i * T, 0.0, 1.0, 0.0]
        A[3] = [0.0, a, 0.0, 1 - a]
        B = np.array([[-T * T / (2 * m)], [-T / m], [0.0], [0.0]])
    else:
        ux = np.array([-p, -d, 1.0])
        A = np.array([[1.0, T, 0.0], [0.0, 1.0, 0.0], [-i * T, 0.0, 1.0]])
        A[0] += (T * T / (2 * m)) * ux
        A[1] += (T / m) * ux
        B = np.array([[-T * T / (2 * m)], [-T / m], [0.0]])
    C = np.zeros((1, A.shape[0]))
    C[0, 0 if input == "position" else 1] = 1.0
    # X = C (zI - A)^-1 B f = -G f  =>  G = -C (zI - A)^-1 B
    sys = ct.ss(A, -B, C, np.zeros((1, 1)), T)
    tf = ct.ss2tf(sys)
    num = np.asarray(tf.num[0][0], float)
    den = np.asarray(tf.den[0][0], float)
    lead = den[0]
    label = (f"G_{'x' if input == 'position' else 'v'}(z), T={T:g} s, m={m:g}, p={p:g}, "
             f"i={i:g}, d={d:g}")
    return LoopModel(input=input, num=tuple(num / lead), den=tuple(den / lead), dt=T,
                     label=label, ss=(A, B, C))


def linear_plant_loop(num: ArrayLike, den: ArrayLike) -> LoopModel:
    """A textbook ``G = num/den`` (``y = G u``, element ``u = -f(y)``); input ``"position"``.

    Raises
    ------
    ValueError
        On an empty/zero denominator or non-finite coefficients.
    """
    n = tuple(float(c) for c in np.atleast_1d(np.asarray(num, float)))
    d = tuple(float(c) for c in np.atleast_1d(np.asarray(den, float)))
    if not d or not any(d):
        raise ValueError(f"linear_plant.den must have a nonzero coefficient, got den={list(d)}")
    return LoopModel(input="position", num=n, den=d,
                     label=f"H(s) = {format_transfer_function(n, d)}")


def scenario_loops(scenario: Any, *, inputs: tuple[str, ...] = ("position", "velocity"),
                   sampled: bool = False) -> dict[str, LoopModel]:
    """The loop models of a scenario, keyed by input.

    Parameters
    ----------
    scenario
        A :class:`lc_monitor.scenario.Scenario`.
    inputs
        Which inputs to build for a mass + PID loop; a textbook ``linear_plant`` has only
        ``"position"`` (the element's input ``y``).
    sampled
        Use the sampled controller at ``scenario.control_period``.

    Returns
    -------
    dict
        ``{input: LoopModel}``.

    Raises
    ------
    ValueError
        On an unknown input or invalid scenario values.
    """
    for inp in inputs:
        check_input(inp)
    if scenario.linear_plant is not None:
        num, den = scenario.linear_plant
        return {"position": linear_plant_loop(num, den)}
    g = scenario.gains
    tf_ = float(getattr(g, "derivative_filter_time_constant", 0.0) or 0.0)
    out: dict[str, LoopModel] = {}
    for inp in inputs:
        if sampled:
            out[inp] = sampled_pid_loop(scenario.mass, g.p, g.i, g.d, scenario.control_period,
                                        input=inp, derivative_filter=tf_)  # type: ignore[arg-type]
        else:
            out[inp] = pid_loop(scenario.mass, g.p, g.i, g.d, input=inp,  # type: ignore[arg-type]
                                derivative_filter=tf_)
    return out
