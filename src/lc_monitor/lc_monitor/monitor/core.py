"""The online limit-cycle monitor's core, shared by the ``monitor`` node and ``lcsim analyze``.

:class:`MonitorCore` (no rclpy) consumes position samples with their velocity when the
``joint_states`` carry one (:meth:`MonitorCore.on_sample`, O(1) amortised: one
:class:`~lc_monitor.measure.LimitCycleDetector` update and one
:class:`~lc_monitor.hunting.HuntingClassifier` update), optionally the joint's reference
(:meth:`MonitorCore.on_reference`, e.g. from a controller's reference or state topic) and the
joint's loop model (:meth:`MonitorCore.set_model`: the sections of a
:class:`~lc_monitor.monitor.joint_models.JointModel`, or why there is none), and reports a
:class:`MonitorStatus`: level OK/WARN, a one-line message, what was measured, whether a cycle is
hunting or commanded motion, what the loop model is predicted to do (or "prediction: no model
for <joint> (why)"), and ``samples`` / ``last_stamp_ns`` so an offline replay can be matched to
what was published online.

The level is WARN only for hunting: a sustained cycle (the detector) that the classifier finds
hunting (stick phases alternating with slips, or an oscillation around a constant reference).
A sustained cycle classified as commanded motion, or not classified, is reported with level OK
("periodic motion, not hunting (...)").
:func:`status_key_values` is the one conversion to the diagnostic key/values and
:func:`parse_key_values` the one conversion back to typed values (:data:`KEY_TYPES`).

The prediction (:func:`predict_sections`) publishes three methods, each labelled: the exact
periodic orbit with its Floquet stability (:func:`lc_monitor.orbit.find_orbit`, the headline
``predicted_*`` values whenever it is found), the stick-slip event map (the fast estimate, with
its error against the orbit) and the describing-function verdict (roots, or no intersection with
the closest approach of ``G`` and ``-1/N``).

Predictions can be slow the first time for a friction model (its DF table is built; a gain change
re-uses it), so the core separates asking from computing: with ``auto_predict=True`` (offline use)
:meth:`MonitorCore.status` computes an out-of-date prediction on the spot; the node uses
``auto_predict=False``, takes :meth:`MonitorCore.prediction_request` to a worker process and hands
the result back with :meth:`MonitorCore.set_prediction`.

Example
-------
>>> core = MonitorCore(auto_predict=False)
>>> core.on_sample(0, 0.0)
>>> core.status().samples
1
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

from lc_monitor.hunting import HUNTING_DEFAULTS, CycleVerdict, HuntingClassifier
from lc_monitor.measure import DETECTOR_KEYS as _DETECTOR_KEYS
from lc_monitor.measure import LimitCycleDetector, LimitCycleMeasurement, detector_settings
from lc_monitor.params import flatten_params, nest_params
from lc_monitor.units import Units, joint_type_of

__all__ = [
    "KEY_TYPES",
    "MAX_ABS_POSITION",
    "NODE_DETECTOR_DEFAULTS",
    "NODE_HUNTING_DEFAULTS",
    "MonitorCore",
    "MonitorStatus",
    "Prediction",
    "parse_key_values",
    "predict_sections",
    "status_key_values",
]

#: Largest position magnitude a live sample may have [m] (see :meth:`MonitorCore.check_sample`).
MAX_ABS_POSITION = 1e12
#: Parameter sections the loop model is built from (others, e.g. ``monitor``, are ignored).
MODEL_SECTIONS = ("plant", "pid", "lcsim")
#: Detector settings the ``monitor`` section may carry (``detector.<name>``).
DETECTOR_KEYS = frozenset(_DETECTOR_KEYS)


@dataclass(frozen=True)
class Prediction:
    """The predicted limit cycle of the loop (position amplitude, the loop's units), by method.

    ``state`` is ``"ok"`` (a cycle is predicted), ``"none"`` (no method finds one; ``reason``
    says why), ``"error"`` (the parameters do not make a loop model), ``"pending"`` (not
    computed yet) or ``"no_model"`` (the joint has no loop model; ``reason`` is ``no model for
    <joint> (why)``). The headline ``amplitude``/``omega``/``period``/``stable``/``method`` is the
    exact orbit (``method="exact-orbit"``, Floquet stability) when it is found; otherwise a
    valid describing-function root, otherwise the stick-slip map, with ``reason`` saying that the
    orbit was not found. ``count`` is the number of cycles the headline method found. The
    ``stick_slip_*`` and ``df_*`` fields carry the other two methods' answers whatever the
    headline.
    """

    state: Literal["ok", "none", "error", "pending", "no_model"]
    amplitude: float = math.nan
    omega: float = math.nan
    period: float = math.nan
    stable: bool | None = None
    reliable: bool | None = None
    """The DF's filter-hypothesis flag when the headline is a DF root, else ``None``."""
    method: str = ""
    count: int = 0
    reason: str = ""
    revision: int = -1
    closest_amplitude: float = math.nan
    """With no DF intersection: where ``G`` and ``-1/N`` come closest (position amplitude)."""
    closest_omega: float = math.nan
    closest_residual: float = math.nan
    """``|1 + G N|`` there: how far the loop is from a DF cycle."""
    floquet_max: float = math.nan
    """Largest Floquet multiplier ``|mu|`` of the orbit (stable when < 1)."""
    orbit_reason: str = ""
    """Why no orbit was found (empty when it was, or for a loop without one to shoot on)."""
    stick_slip_amplitude: float = math.nan
    stick_slip_period: float = math.nan
    stick_slip_omega: float = math.nan
    stick_slip_stable: bool | None = None
    stick_slip_amplitude_error: float = math.nan
    """``A_map / A_orbit - 1`` (NaN unless both found a cycle)."""
    stick_slip_period_error: float = math.nan
    """``T_map / T_orbit - 1``."""
    stick_slip_reason: str = ""
    df_state: str = ""
    """``"roots"`` (valid DF intersections), ``"none"`` (no intersection) or ``""``."""
    df_method: str = ""
    df_amplitude: float = math.nan
    df_omega: float = math.nan
    df_period: float = math.nan
    df_stable: bool | None = None
    df_reliable: bool | None = None
    df_count: int = 0
    """Valid DF roots (passive, in the DF's domain; the printed eq. 23 never counts)."""
    df_reason: str = ""
    """The DF's no-intersection reason (closest approach), or why its roots are not valid."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary (NaN becomes None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


@dataclass(frozen=True)
class MonitorStatus:
    """What the monitor reports: level, message, measured and predicted values."""

    level: Literal["OK", "WARN"]
    message: str
    samples: int
    last_stamp_ns: int | None
    detected: bool
    measured: LimitCycleMeasurement
    predicted: Prediction
    revision: int = 0
    """Revision of the loop parameters; ``predicted.revision`` lags it while re-predicting."""
    hunting: CycleVerdict | None = None
    """The classification of the last completed cycle (None before the first)."""
    hunting_cycles: int = 0
    """Cycles classified so far."""
    joint_type: str | None = None
    """``prismatic`` or ``revolute`` (the units of the values), None when not known."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary."""
        return {"level": self.level, "message": self.message, "samples": self.samples,
                "last_stamp_ns": self.last_stamp_ns, "detected": self.detected,
                "joint_type": self.joint_type,
                "measured": self.measured.to_dict(), "predicted": self.predicted.to_dict(),
                "hunting": None if self.hunting is None else self.hunting.to_dict(),
                "hunting_cycles": self.hunting_cycles}


NODE_DETECTOR_DEFAULTS: dict[str, Any] = {
    "cycles": 4, "amplitude_tolerance": 0.05, "period_tolerance": 0.05, "growth_tolerance": 0.01,
    "min_amplitude": 1e-9, "min_relative_amplitude": 1e-6, "hysteresis": 0.0,
    "noise_factor": 10.0, "early_cycles": 2, "early_tolerance": 0.1, "stale_factor": 2.0,
    "swing_fraction": 0.3,
}
"""The monitor node's ``detector.*`` parameter defaults (here, so ``lcsim analyze`` uses the
same ones without importing the node)."""

NODE_HUNTING_DEFAULTS: dict[str, float] = dict(HUNTING_DEFAULTS)
"""The monitor node's ``hunting.*`` parameter defaults: the classifier's own
(:data:`lc_monitor.hunting.HUNTING_DEFAULTS`), named here beside the detector's so node and
``lcsim analyze`` read both from one place."""

def _df_part(result: Any) -> dict[str, Any]:
    """The ``df_*`` and ``closest_*`` fields of a :class:`Prediction` from a DF result.

    The best valid root is stable and reliable first, then stable, then any (ties keep
    ``predict_scenario``'s order). The paper's eq. 23 as printed is never a prediction: it is
    dimensionally wrong and only appears in the audit (``lcsim predict``/``report``).
    """
    roots = [e for e in result.estimates if e.valid and "eq23" not in str(e.method)]
    misses = list(result.no_intersection)
    out: dict[str, Any] = {}
    if roots:
        best = min(roots, key=lambda e: (0 if e.stable else 1, 0 if e.reliable else 1))
        out.update(df_state="roots", df_method=str(best.method),
                   df_amplitude=float(best.position_amplitude), df_omega=float(best.omega),
                   df_period=float(best.period), df_stable=bool(best.stable),
                   df_reliable=bool(best.reliable), df_count=len(roots))
        return out
    invalid = [e for e in result.estimates if not e.valid and "eq23" not in str(e.method)]
    why = [f"{e.method} root at A = {e.position_amplitude:.4g}, w = {e.omega:.4g} rad/s is "
           f"invalid: {e.invalid_reason}" for e in invalid]
    if misses:
        near = min(misses, key=lambda m: m.closest_residual
                   if math.isfinite(m.closest_residual) else math.inf)
        why.insert(0, near.reason)
        out.update(closest_amplitude=float(near.closest_amplitude),
                   closest_omega=float(near.closest_omega),
                   closest_residual=float(near.closest_residual), df_method=str(near.method))
    out.update(df_state="none", df_reason="; ".join(why) or "no intersection in the search box")
    return out


def _pick(cycles: Any, revision: int) -> Prediction:
    """The :class:`Prediction` of a :class:`lc_monitor.predict.CyclePredictions`.

    Headline: the exact orbit when found; else a valid DF root; else the stick-slip map (each
    fallback says the orbit was not found); else ``state="none"`` with every method's reason.
    A DF whose loop leaves out part of the PID (an integrator dead band, a friction
    feed-forward: ``df.notes``) is no fallback: its root would be another loop's cycle.
    """
    from lc_monitor.predict import ORBIT_METHOD, STICK_SLIP_METHOD

    kw: dict[str, Any] = {"revision": revision, **_df_part(cycles.df)}
    orbit, ss = cycles.orbit, cycles.stick_slip
    if ss is not None and ss.found:
        kw.update(stick_slip_amplitude=float(ss.amplitude), stick_slip_period=float(ss.period),
                  stick_slip_omega=float(ss.omega), stick_slip_stable=ss.stable)
        err = cycles.error_vs_orbit
        if err is not None:
            kw.update(stick_slip_amplitude_error=err["amplitude"],
                      stick_slip_period_error=err["period"])
    elif ss is not None:
        kw["stick_slip_reason"] = str(ss.reason)
    elif cycles.stick_slip_error:
        kw["stick_slip_reason"] = cycles.stick_slip_error
    if orbit is not None and orbit.found:
        return Prediction(state="ok", amplitude=float(orbit.amplitude), omega=float(orbit.omega),
                          period=float(orbit.period), stable=orbit.stable, method=ORBIT_METHOD,
                          count=1, floquet_max=float(orbit.max_multiplier),
                          reason=f"Floquet max |mu| = {orbit.max_multiplier:.3g}", **kw)
    no_orbit = ""
    if orbit is not None:
        kw["orbit_reason"] = str(orbit.reason)
        no_orbit = f"exact orbit not found: {orbit.reason}"
    df_left_out = tuple(getattr(cycles.df, "notes", ()))
    if kw["df_state"] == "roots" and not df_left_out:
        return Prediction(state="ok", amplitude=kw["df_amplitude"], omega=kw["df_omega"],
                          period=kw["df_period"], stable=kw["df_stable"],
                          reliable=kw["df_reliable"], method=kw["df_method"],
                          count=kw["df_count"], reason=no_orbit, **kw)
    if ss is not None and ss.found:
        return Prediction(state="ok", amplitude=float(ss.amplitude), omega=float(ss.omega),
                          period=float(ss.period), stable=ss.stable, method=STICK_SLIP_METHOD,
                          count=1, reason=no_orbit, **kw)
    why = [f"DF: {kw['df_reason']}" if not df_left_out else f"DF: not used: {df_left_out[0]}"]
    if kw.get("stick_slip_reason"):
        why.append(f"stick-slip map: {kw['stick_slip_reason']}")
    if no_orbit:
        why.append(no_orbit)
    return Prediction(state="none", reason="; ".join(why), **kw)


def predict_sections(sections: Mapping[str, Any], name: str = "online",
                     revision: int = -1) -> Prediction:
    """Predict the limit cycle of the loop the parameter sections describe.

    Parameters
    ----------
    sections : mapping
        ``{"plant": {...flat or nested params...}, "pid": {...}, "lcsim": {...}}``.
    name : str
        Scenario name for messages.
    revision : int
        Parameter revision this prediction is for (copied into the result).

    Returns
    -------
    Prediction
        ``state="error"`` with the reason when the parameters make no valid scenario.
    """
    from lc_monitor.predict import predict_cycles
    from lc_monitor.scenario import scenario_from_sections

    try:
        secs = {sec: {"ros__parameters": dict(body)} for sec, body in sections.items()
                if sec in MODEL_SECTIONS and body}
        if "plant" not in secs or "pid" not in secs:
            missing = [s for s in ("plant", "pid") if s not in secs]
            return Prediction(state="error", revision=revision,
                              reason=f"no parameters of {', '.join(missing)} yet")
        _keep_model_friction(secs["plant"]["ros__parameters"])
        scenario = scenario_from_sections(secs, name)
        # Velocity input is the same motion (N_v(A, w) = N_x(A/w, w)/(jw)): same roots, half work.
        cycles = predict_cycles(scenario, inputs=("position",), paper_eq23=False)
        return _pick(cycles, revision)
    except ValueError as err:
        return Prediction(state="error", reason=str(err).splitlines()[0], revision=revision)


def _keep_model_friction(plant: dict[str, Any]) -> None:
    """Drop friction parameters the configured model does not have.

    The plant node declares every model's parameters (so a live model change works), and its
    parameter services and start-up ``/parameter_events`` report all of them.
    """
    from friction_plant.models import make_model

    fr = plant.get("friction")
    if not isinstance(fr, dict) or "model" not in fr:
        return
    try:
        known = set(make_model(str(fr["model"])).params)
    except ValueError:
        return  # unknown model: scenario_from_sections reports it by name
    for key in [k for k in fr if k != "model" and k not in known]:
        del fr[key]


def detector_config(params: Mapping[str, Any]) -> dict[str, Any]:
    """Detector keyword arguments from ``detector.*`` (or bare) keys of the monitor section.

    The same conversion as scenarios use, :func:`lc_monitor.measure.detector_settings`
    (``ValueError`` naming the key and the value on a bad one).
    """
    return detector_settings(params)


class MonitorCore:
    """Incremental limit-cycle measurement plus the loop's predicted cycle.

    Parameters
    ----------
    detector : mapping or None
        :class:`LimitCycleDetector` keyword arguments (``ValueError`` on a bad one).
    hunting : mapping or None
        :class:`~lc_monitor.hunting.HuntingClassifier` keyword arguments (``ValueError`` on a
        bad one; :func:`lc_monitor.hunting.hunting_settings` reads them from ``hunting.*``).
    auto_predict : bool
        Compute an out-of-date prediction inside :meth:`status` (offline use). The node passes
        False and computes predictions elsewhere (:meth:`prediction_request`).
    name : str
        Scenario name used in prediction messages.

    Raises
    ------
    ValueError
        Bad detector or classifier configuration.
    """

    def __init__(self, *, detector: Mapping[str, Any] | None = None,
                 hunting: Mapping[str, float] | None = None, auto_predict: bool = True,
                 name: str = "online") -> None:
        self._det_config = dict(detector or {})
        self._det = LimitCycleDetector(**self._det_config)
        self._hunt = HuntingClassifier(**dict(hunting or {}))
        self._cycles_seen = 0       # detector cycles handed to the classifier
        self.auto_predict = bool(auto_predict)
        self.name = name
        self._sections: dict[str, dict[str, Any]] = {}  # the model, flat names per section
        self._revision = 0          # bumped by every change of the model
        self._prediction = Prediction(state="pending", reason="no model given", revision=-1)
        self._samples = 0
        self._last_ns: int | None = None
        self._joint_type: tuple[str, str] | None = None  # (type, source) given from outside
        self._model_type: tuple[str, str] | None = None  # (type, source) of the model's mechanics

    # ---------------------------------------------------------------- inputs
    def check_sample(self, stamp_ns: int, position: float) -> str | None:
        """Why the node should ignore this live sample, or None to take it.

        A live topic can carry anything: a non-finite position, one beyond
        :data:`MAX_ABS_POSITION` (it would overflow the amplitude estimates), or a stamp that does
        not come after the last one taken (a duplicate, out of order, or zero).
        """
        if not abs(position) <= MAX_ABS_POSITION:  # NaN fails too
            return (f"position {position!r} not finite or beyond {MAX_ABS_POSITION:g}: "
                    "sample ignored")
        last = self._last_ns
        if last is not None and stamp_ns <= last:
            kind = "duplicate" if stamp_ns == last else "backwards"
            return f"{kind} stamp {stamp_ns} ns (last {last} ns): sample ignored"
        return None

    def on_sample(self, stamp_ns: int, position: float, velocity: float = math.nan) -> None:
        """Consume one sample; a non-finite position is skipped.

        Parameters
        ----------
        stamp_ns : int
            Sample stamp [ns].
        position : float
            Joint position [m or rad].
        velocity : float
            Joint velocity from the same ``joint_states`` [m/s or rad/s]; NaN (the default)
            when the message has none. The classifier uses it when it agrees with the
            positions, and estimates the velocity from the positions otherwise.

        Raises
        ------
        ValueError
            If the stamp goes back in time (from the detector).
        """
        if not math.isfinite(position):
            return
        det = self._det
        before = det.samples
        t = stamp_ns * 1e-9
        det.update(t, position)
        self._samples += 1
        self._last_ns = int(stamp_ns)
        if det.samples != before:  # the classifier takes exactly the samples the detector took
            self._hunt.update(t, position, velocity)
            if det.total_cycles != self._cycles_seen:
                self._cycles_seen = det.total_cycles
                self._hunt.end_cycle(det.history[-1])

    def on_reference(self, stamp_ns: int, value: float) -> None:
        """The joint's reference (setpoint) from now on; held until the next one.

        For a controller's reference or state topic (the node plumbing subscribes it). The
        reference applies to the position samples that come after it, so a topic that publishes
        only on change works as well as one that publishes with every sample. With a reference
        known over a whole cycle, a cycle around a constant reference is hunting and one that
        follows a moving reference is commanded, whatever its shape. A non-finite value makes
        the reference unknown again.

        Raises
        ------
        ValueError
            If the stamp is earlier than the previous reference's.
        """
        self._hunt.on_reference(stamp_ns * 1e-9, value)

    def set_model(self, sections: Mapping[str, Mapping[str, Any]] | None, reason: str = "", *,
                  joint_type: str | None = None, source: str = "model") -> bool:
        """Use this loop model from now on (the whole of it), or say there is none.

        Parameters
        ----------
        sections : mapping or None
            ``{"plant": {...}, "pid": {...}, "lcsim": {...}}`` (nested or flat names), what
            :attr:`JointModel.sections <lc_monitor.monitor.joint_models.JointModel.sections>`
            holds; None: the joint has no model.
        reason : str
            Without a model: the one-line why, ``no model for <joint> (...)``; the prediction
            then says it (state ``no_model``) instead of waiting for ever.
        joint_type : str or None
            The mechanics' joint type when they are known (also without a full model; default:
            ``plant.joint_type`` of ``sections``): the joint's units unless
            :meth:`set_joint_type` gives them.
        source : str
            Where that joint type comes from (a node name, a model file).

        Returns
        -------
        bool
            Whether anything the status shows changed (a new model to predict, or a new reason).

        A changed model bumps :attr:`revision`, so the current prediction is out of date and
        :meth:`prediction_request` asks for the new one.
        """
        flat = {} if sections is None else {
            sec: flatten_params(body) for sec, body in sections.items()
            if sec in MODEL_SECTIONS and body}
        if joint_type is None and flat:
            joint_type = flat.get("plant", {}).get("joint_type")
        kind = joint_type_of(joint_type) if isinstance(joint_type, str) else None
        model_type = None if kind is None else (kind, source)
        changed = model_type != self._model_type
        self._model_type = model_type
        if flat != self._sections:
            self._sections = flat
            self._revision += 1
            changed = True
        pred = self._prediction
        if not flat:
            if pred.state != "no_model" or pred.reason != reason or pred.revision != self._revision:
                self._prediction = Prediction(state="no_model", reason=reason,
                                              revision=self._revision)
                changed = True
        elif pred.state == "no_model" or pred.revision < 0:
            # a model again: nothing computed for it yet (the old revision keeps it out of date)
            self._prediction = Prediction(state="pending", reason="not computed yet",
                                          revision=pred.revision)
        return changed

    def set_joint_type(self, joint_type: str | None, source: str = "") -> None:
        """Set the joint's type from outside the loop model (a parameter, the URDF), which
        overrides the model's; None returns to the model's.

        Raises
        ------
        ValueError
            For a type that has no units (not ``prismatic``, ``revolute`` or ``continuous``).
        """
        if joint_type is None:
            self._joint_type = None
            return
        kind = joint_type_of(joint_type)
        if kind is None:
            raise ValueError(f"joint type must be prismatic, revolute or continuous, got "
                             f"{joint_type!r}")
        self._joint_type = (kind, source)

    @property
    def joint_type(self) -> tuple[str | None, str]:
        """``(type, source)``: the type given by :meth:`set_joint_type` (its source), else the
        model's mechanics' (:meth:`set_model`, its source), else ``(None, "")``: unknown."""
        if self._joint_type is not None:
            return self._joint_type
        return self._model_type if self._model_type is not None else (None, "")

    @property
    def samples(self) -> int:
        """Samples consumed so far (O(1); :meth:`status` reports the same count)."""
        return self._samples

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the last sample consumed (None before the first)."""
        return self._last_ns

    # ---------------------------------------------------------------- prediction plumbing
    @property
    def revision(self) -> int:
        """Revision of the loop parameters (each effective change adds one)."""
        return self._revision

    def prediction_request(self) -> tuple[int, dict[str, dict[str, Any]]] | None:
        """``(revision, sections)`` to predict if the current prediction is out of date."""
        if self._prediction.revision == self._revision or not self._sections:
            return None
        return self._revision, {k: nest_params(v) for k, v in copy.deepcopy(self._sections).items()}

    def set_prediction(self, prediction: Prediction) -> bool:
        """Install a prediction computed for ``prediction.revision``; stale ones are ignored."""
        if prediction.revision < self._prediction.revision:
            return False
        self._prediction = prediction
        return True

    @property
    def prediction(self) -> Prediction:
        """The current prediction (possibly for an older revision; see :attr:`revision`)."""
        return self._prediction

    # ---------------------------------------------------------------- output
    @property
    def units(self) -> Units:
        """Units of the joint (:attr:`joint_type`; unknown when nobody says)."""
        kind = self.joint_type[0]
        return Units.unknown() if kind is None else Units.of(kind)

    def cycle_detected(self) -> bool:
        """Whether a sustained cycle is under way (the detector's early flag or full verdict)."""
        return bool(self._det.sustained)

    def level_key(self) -> tuple[bool, str]:
        """What the level depends on, in O(1): a sustained cycle under way, and the last cycle's
        verdict (``""`` before the first). A level change (OK <-> WARN) changes it; the node
        compares it between publications to publish at once."""
        hunt = self._hunt.verdict
        return bool(self._det.sustained), "" if hunt is None else hunt.verdict

    def status(self) -> MonitorStatus:
        """The current status; O(detector cycles) plus, with ``auto_predict``, a prediction."""
        if self.auto_predict:
            req = self.prediction_request()
            if req is not None:
                self.set_prediction(predict_sections(req[1], self.name, req[0]))
        meas = self._det.result()
        detected = bool(meas.detected or self._det.sustained)
        pred = self._prediction
        hunt = self._hunt.verdict
        level: Literal["OK", "WARN"] = "OK"
        if detected:
            amp = meas.amplitude if math.isfinite(meas.amplitude) else math.nan
            per = meas.period
            if not math.isfinite(amp) and self._det.history:
                last = self._det.history[-1]
                amp, per = last.amplitude, last.period
            size = f"amplitude {amp:.4g}{self.units.suffix('position')}, period {per:.4g} s"
            if hunt is not None and hunt.verdict == "hunting":
                msg = f"limit cycle: {size}"
                level = "WARN"
            else:
                why = "not classified yet" if hunt is None else hunt.reason
                what = "not hunting" if hunt is not None and hunt.verdict == "commanded" \
                    else "hunting not established"
                msg = f"periodic motion, {what} ({why}): {size}"
        else:
            msg = "no limit cycle"
        if pred.state == "ok":
            msg += (f"; predicted {pred.amplitude:.4g}{self.units.suffix('position')}, "
                    f"{pred.period:.4g} s "
                    f"({'stable' if pred.stable else 'unstable'}, {pred.method})")
        elif pred.state == "none":
            msg += "; none predicted"
        elif pred.state == "no_model":
            msg += f"; prediction: {pred.reason}"
        return MonitorStatus(level=level, message=msg, samples=self._samples,
                             last_stamp_ns=self._last_ns, detected=detected, measured=meas,
                             predicted=pred, revision=self._revision, hunting=hunt,
                             hunting_cycles=self._hunt.total_cycles,
                             joint_type=self.joint_type[0])


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else "nan"
    return str(v)


def _stability(v: bool | None) -> str:
    return "" if v is None else "stable" if v else "unstable"


def _reliability(v: bool | None) -> str:
    return "" if v is None else "reliable" if v else "unreliable"


KEY_TYPES: dict[str, str] = {
    "samples": "int",
    "last_stamp_ns": "int?",
    "detected": "bool",
    "joint_type": "str?",
    "measured_amplitude": "float",
    "measured_period": "float",
    "measured_omega": "float",
    "measured_frequency": "float",
    "measured_mean": "float",
    "measured_cycles": "int",
    "predicted_state": "str",
    "predicted_amplitude": "float",
    "predicted_period": "float",
    "predicted_omega": "float",
    "predicted_frequency": "float",
    "predicted_stability": "str?",
    "predicted_method": "str",
    "predicted_reliability": "str?",
    "predicted_count": "int",
    "predicted_reason": "str",
    "predicted_closest_amplitude": "float",
    "predicted_closest_omega": "float",
    "predicted_closest_residual": "float",
    "predicted_floquet_max": "float",
    "predicted_orbit_reason": "str",
    "predicted_stick_slip_amplitude": "float",
    "predicted_stick_slip_period": "float",
    "predicted_stick_slip_omega": "float",
    "predicted_stick_slip_stability": "str?",
    "predicted_stick_slip_amplitude_error_vs_orbit": "float",
    "predicted_stick_slip_period_error_vs_orbit": "float",
    "predicted_stick_slip_reason": "str",
    "predicted_df_state": "str",
    "predicted_df_method": "str",
    "predicted_df_amplitude": "float",
    "predicted_df_period": "float",
    "predicted_df_omega": "float",
    "predicted_df_stability": "str?",
    "predicted_df_reliability": "str?",
    "predicted_df_count": "int",
    "predicted_df_reason": "str",
    "hunting_verdict": "str?",
    "hunting_reason": "str",
    "hunting_cycles": "int",
    "hunting_dwell_fraction": "float",
    "hunting_dwell_count": "int",
    "hunting_longest_dwell": "float",
    "hunting_peak_speed": "float",
    "hunting_speed_threshold": "float",
    "hunting_noise_ratio": "float",
    "hunting_velocity_source": "str?",
    "hunting_reference_motion": "float",
}
"""Every diagnostic key the monitor publishes and its type: ``int``, ``float`` (``nan`` for a
non-finite value), ``bool`` (``true``/``false``), ``str``; a ``?`` marks one that may be empty
(``""``: unknown). :func:`parse_key_values` turns them into JSON-ready values (``null`` for
non-finite or empty), the schema of ``lcsim simulate``."""


def status_key_values(status: MonitorStatus) -> dict[str, str]:
    """The diagnostic key/values of a status (what the node publishes, what analyze compares).

    Floats are written with ``repr`` (round-trip exact), NaN as ``nan``, booleans as
    ``true``/``false``; the keys are those of :data:`KEY_TYPES`, in its order.
    """
    m, p, h = status.measured, status.predicted, status.hunting
    kv: dict[str, Any] = {
        "samples": status.samples,
        "last_stamp_ns": status.last_stamp_ns if status.last_stamp_ns is not None else "",
        "detected": status.detected,
        "joint_type": status.joint_type or "",
        "measured_amplitude": m.amplitude,
        "measured_period": m.period,
        "measured_omega": m.omega,
        "measured_frequency": m.omega / (2 * math.pi) if math.isfinite(m.omega) else math.nan,
        "measured_mean": m.mean,
        "measured_cycles": m.cycles,
        "predicted_state": p.state,
        "predicted_amplitude": p.amplitude,
        "predicted_period": p.period,
        "predicted_omega": p.omega,
        "predicted_frequency": p.omega / (2 * math.pi) if math.isfinite(p.omega) else math.nan,
        "predicted_stability": _stability(p.stable),
        "predicted_method": p.method,
        "predicted_reliability": _reliability(p.reliable),
        "predicted_count": p.count,
        "predicted_reason": p.reason,
        "predicted_closest_amplitude": p.closest_amplitude,
        "predicted_closest_omega": p.closest_omega,
        "predicted_closest_residual": p.closest_residual,
        "predicted_floquet_max": p.floquet_max,
        "predicted_orbit_reason": p.orbit_reason,
        "predicted_stick_slip_amplitude": p.stick_slip_amplitude,
        "predicted_stick_slip_period": p.stick_slip_period,
        "predicted_stick_slip_omega": p.stick_slip_omega,
        "predicted_stick_slip_stability": _stability(p.stick_slip_stable),
        "predicted_stick_slip_amplitude_error_vs_orbit": p.stick_slip_amplitude_error,
        "predicted_stick_slip_period_error_vs_orbit": p.stick_slip_period_error,
        "predicted_stick_slip_reason": p.stick_slip_reason,
        "predicted_df_state": p.df_state,
        "predicted_df_method": p.df_method,
        "predicted_df_amplitude": p.df_amplitude,
        "predicted_df_period": p.df_period,
        "predicted_df_omega": p.df_omega,
        "predicted_df_stability": _stability(p.df_stable),
        "predicted_df_reliability": _reliability(p.df_reliable),
        "predicted_df_count": p.df_count,
        "predicted_df_reason": p.df_reason,
        # the last classified cycle (empty / NaN before the first)
        "hunting_verdict": "" if h is None else h.verdict,
        "hunting_reason": "" if h is None else h.reason,
        "hunting_cycles": status.hunting_cycles,
        "hunting_dwell_fraction": math.nan if h is None else h.dwell_fraction,
        "hunting_dwell_count": 0 if h is None else h.dwell_count,
        "hunting_longest_dwell": math.nan if h is None else h.longest_dwell,
        "hunting_peak_speed": math.nan if h is None else h.peak_speed,
        "hunting_speed_threshold": math.nan if h is None else h.speed_threshold,
        "hunting_noise_ratio": math.nan if h is None else h.noise_ratio,
        "hunting_velocity_source": "" if h is None else h.velocity_source,
        "hunting_reference_motion": math.nan if h is None else h.reference_motion,
    }
    # (No revision numbers here: online and offline cores count parameter updates differently,
    # and lcsim analyze compares every key both sides publish.)
    return {k: _fmt(v) for k, v in kv.items()}


def parse_key_values(values: Mapping[str, str]) -> dict[str, Any]:
    """Typed values of the monitor's diagnostic key/values (the inverse of
    :func:`status_key_values`, by :data:`KEY_TYPES`).

    Numbers become ``int``/``float``, ``true``/``false`` booleans, and a non-finite float or an
    empty optional value ``None`` (JSON ``null``).

    Raises
    ------
    ValueError
        On a key not in :data:`KEY_TYPES` or a value that does not parse as its type.
    """
    out: dict[str, Any] = {}
    for key, text in values.items():
        kind = KEY_TYPES.get(key)
        if kind is None:
            raise ValueError(f"unknown monitor diagnostic key {key!r} (value {text!r})")
        try:
            out[key] = _parse(kind, text)
        except ValueError:
            raise ValueError(f"monitor diagnostic {key}={text!r} is not a {kind}") from None
    return out


def _parse(kind: str, text: str) -> Any:
    if kind.endswith("?"):
        if text == "":
            return None
        kind = kind[:-1]
    if kind == "int":
        return int(text)
    if kind == "float":
        v = float(text)
        return v if math.isfinite(v) else None
    if kind == "bool":
        if text not in ("true", "false"):
            raise ValueError(text)
        return text == "true"
    return text
