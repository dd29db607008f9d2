"""The online limit-cycle monitor's core, shared by the ``monitor`` node and ``lcsim analyze``.

:class:`MonitorCore` (no rclpy) consumes position samples (:meth:`MonitorCore.on_sample`, O(1)
amortised: one :class:`~lc_monitor.measure.LimitCycleDetector` update) and node parameters
(:meth:`MonitorCore.on_parameters`, from the parameter services at start-up and from
``/parameter_events``), and reports a :class:`MonitorStatus`: level OK/WARN, a one-line message,
what was measured, what the describing-function prediction of the loop built from the parameters
says, and ``samples`` / ``last_stamp_ns`` so an offline replay can be matched to what was
published online. :func:`status_key_values` is the one conversion to the diagnostic key/values.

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

from lc_monitor.measure import LimitCycleDetector, LimitCycleMeasurement
from lc_monitor.params import flatten_params, nest_params

__all__ = [
    "MonitorCore",
    "MonitorStatus",
    "Prediction",
    "predict_sections",
    "status_key_values",
]

#: Parameter sections the loop model is built from (others, e.g. ``monitor``, are ignored).
MODEL_SECTIONS = ("plant", "pid", "lcsim")
#: Node-only keys that are not part of the scenario's loop model (clocking, ROS bookkeeping).
_NODE_ONLY = frozenset({
    "use_sim_time", "start_type_description_service", "clock_mode", "command_timeout",
    "lockstep_timeout", "publish_friction", "wait_for_subscribers", "end_time", "joint_name",
})
#: Detector settings the ``monitor`` section may carry (``detector.<name>``).
DETECTOR_KEYS = frozenset({
    "cycles", "amplitude_tolerance", "period_tolerance", "growth_tolerance", "min_amplitude",
    "min_relative_amplitude", "hysteresis", "noise_factor", "early_cycles", "early_tolerance",
    "stale_factor", "swing_fraction",
})
_INT_DETECTOR_KEYS = frozenset({"cycles", "early_cycles"})


@dataclass(frozen=True)
class Prediction:
    """The primary predicted limit cycle of the loop (position amplitude, SI units).

    ``state`` is ``"ok"`` (a cycle is predicted), ``"none"`` (the DF analysis finds no
    intersection; ``reason`` says why), ``"error"`` (the parameters do not make a loop model) or
    ``"pending"`` (not computed yet). ``count`` is the number of intersections found.
    """

    state: Literal["ok", "none", "error", "pending"]
    amplitude: float = math.nan
    omega: float = math.nan
    period: float = math.nan
    stable: bool | None = None
    reliable: bool | None = None
    method: str = ""
    count: int = 0
    reason: str = ""
    revision: int = -1
    closest_amplitude: float = math.nan
    """With ``state="none"``: where ``G`` and ``-1/N`` come closest (position amplitude, m)."""
    closest_omega: float = math.nan
    closest_residual: float = math.nan
    """``|1 + G N|`` there: how far the loop is from a cycle."""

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

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary."""
        return {"level": self.level, "message": self.message, "samples": self.samples,
                "last_stamp_ns": self.last_stamp_ns, "detected": self.detected,
                "measured": self.measured.to_dict(), "predicted": self.predicted.to_dict()}


NODE_DETECTOR_DEFAULTS: dict[str, Any] = {
    "cycles": 4, "amplitude_tolerance": 0.05, "period_tolerance": 0.05, "growth_tolerance": 0.01,
    "min_amplitude": 1e-9, "min_relative_amplitude": 1e-6, "hysteresis": 0.0,
    "noise_factor": 10.0, "early_cycles": 2, "early_tolerance": 0.1, "stale_factor": 2.0,
    "swing_fraction": 0.3,
}
"""The monitor node's ``detector.*`` parameter defaults (here, so ``lcsim analyze`` uses the
same ones without importing the node)."""

STICK_SLIP_METHOD = "stick-slip-map"
"""Method name of the stick-slip event map when it stands in for a DF that finds no cycle."""


def _pick(result: Any, revision: int, scenario: Any = None) -> Prediction:
    """Choose the primary estimate of the loop.

    A describing-function intersection wins when there is one (stable and reliable first, then
    stable, then any). When the DF finds none — the usual case for PID hunting with stiction,
    where G_x(jw) never enters the quadrant of a passive friction's -1/N — the stick-slip event
    map (:func:`lc_monitor.stickslip.stick_slip_cycle`) predicts the cycle instead, and the DF's
    verdict is kept in ``reason``. The paper's eq. 23 as printed is never a prediction: it is
    dimensionally wrong and only appears in the audit (``lcsim predict``/``report``).
    """
    est = [e for e in getattr(result, "estimates", ()) if "eq23" not in str(e.method)]
    if est:
        def rank(e: Any) -> tuple[int, int]:
            return (0 if e.stable else 1, 0 if e.reliable else 1)
        best = min(est, key=rank)  # min is stable: ties keep predict_scenario's order
        return Prediction(state="ok", amplitude=float(best.position_amplitude),
                          omega=float(best.omega), period=float(best.period),
                          stable=bool(best.stable), reliable=bool(best.reliable),
                          method=str(best.method), count=len(est), revision=revision)
    misses = list(getattr(result, "no_intersection", ()))
    near = None
    if misses:
        near = min(misses, key=lambda m: m.closest_residual
                   if math.isfinite(m.closest_residual) else math.inf)
    df_reason = near.reason if near is not None else "no intersection in the search box"
    closest_amplitude = closest_omega = closest_residual = math.nan
    if near is not None:
        closest_amplitude = float(near.closest_amplitude)
        closest_omega = float(near.closest_omega)
        closest_residual = float(near.closest_residual)
    if scenario is not None and scenario.linear_plant is None:
        from lc_monitor.stickslip import stick_slip_cycle

        try:
            ss = stick_slip_cycle(scenario)
        except ValueError:
            ss = None
        if ss is not None and ss.found:
            return Prediction(state="ok", amplitude=float(ss.amplitude),
                              omega=float(ss.omega), period=float(ss.period),
                              stable=ss.stable, reliable=None, method=STICK_SLIP_METHOD,
                              count=1, revision=revision,
                              reason=f"DF: {df_reason}", closest_amplitude=closest_amplitude,
                              closest_omega=closest_omega, closest_residual=closest_residual)
        if ss is not None:
            df_reason = f"{df_reason}; stick-slip map: {ss.reason}"
    return Prediction(state="none", reason=df_reason, revision=revision,
                      closest_amplitude=closest_amplitude, closest_omega=closest_omega,
                      closest_residual=closest_residual)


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
    from lc_monitor.predict import predict_scenario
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
        result = predict_scenario(scenario, inputs=("position",), paper_eq23=False)
        return _pick(result, revision, scenario)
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
    """Detector keyword arguments from ``detector.*`` (or bare) keys of the monitor section."""
    out: dict[str, Any] = {}
    for key, val in params.items():
        leaf = key[len("detector."):] if key.startswith("detector.") else key
        if leaf in DETECTOR_KEYS:
            out[leaf] = int(val) if leaf in _INT_DETECTOR_KEYS else float(val)
    return out


class MonitorCore:
    """Incremental limit-cycle measurement plus the loop's predicted cycle.

    Parameters
    ----------
    detector : mapping or None
        :class:`LimitCycleDetector` keyword arguments (``ValueError`` on a bad one).
    auto_predict : bool
        Compute an out-of-date prediction inside :meth:`status` (offline use). The node passes
        False and computes predictions elsewhere (:meth:`prediction_request`).
    name : str
        Scenario name used in prediction messages.

    Raises
    ------
    ValueError
        Bad detector configuration.
    """

    def __init__(self, *, detector: Mapping[str, Any] | None = None, auto_predict: bool = True,
                 name: str = "online") -> None:
        self._det_config = dict(detector or {})
        self._det = LimitCycleDetector(**self._det_config)
        self.auto_predict = bool(auto_predict)
        self.name = name
        self._sections: dict[str, dict[str, Any]] = {}
        self._revision = 0          # bumped by every parameter change that affects the model
        self._prediction = Prediction(state="pending", reason="no parameters yet", revision=-1)
        self._samples = 0
        self._last_ns: int | None = None

    # ---------------------------------------------------------------- inputs
    def on_sample(self, stamp_ns: int, position: float) -> None:
        """Consume one sample (stamp in integer ns, position in m); non-finite ones are skipped.

        Raises
        ------
        ValueError
            If the stamp goes back in time (from the detector).
        """
        if not math.isfinite(position):
            return
        self._det.update(stamp_ns * 1e-9, position)
        self._samples += 1
        self._last_ns = int(stamp_ns)

    def on_parameters(self, node: str, params: Mapping[str, Any]) -> None:
        """Merge parameters of ``node`` (flat dotted or nested names); re-predict if they matter.

        ``node`` may carry a namespace (``/plant``); keys that only configure the node
        (clocking, ``use_sim_time``, ...) do not invalidate the prediction. A changed
        ``friction.model`` drops the friction parameters of the old model.
        """
        sec = str(node).rstrip("/").rsplit("/", 1)[-1]
        flat = flatten_params(params)
        if sec not in MODEL_SECTIONS:
            return
        cur = self._sections.setdefault(sec, {})
        changed = False
        model = flat.get("friction.model")
        if sec == "plant" and model is not None and cur.get("friction.model") not in (None, model):
            for key in [k for k in cur if k.startswith("friction.")]:
                if key not in flat:
                    del cur[key]
            changed = True
        for key, val in flat.items():
            if key in _NODE_ONLY or key.startswith("qos_overrides."):
                continue
            if cur.get(key, _MISSING) != val:
                cur[key] = val
                changed = True
        if changed:
            self._revision += 1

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
    def cycle_detected(self) -> bool:
        """Whether a sustained cycle is under way (the detector's early flag or full verdict)."""
        return bool(self._det.sustained)

    def status(self) -> MonitorStatus:
        """The current status; O(detector cycles) plus, with ``auto_predict``, a prediction."""
        if self.auto_predict:
            req = self.prediction_request()
            if req is not None:
                self.set_prediction(predict_sections(req[1], self.name, req[0]))
        meas = self._det.result()
        detected = bool(meas.detected or self._det.sustained)
        pred = self._prediction
        if detected:
            amp = meas.amplitude if math.isfinite(meas.amplitude) else math.nan
            per = meas.period
            if not math.isfinite(amp) and self._det.history:
                last = self._det.history[-1]
                amp, per = last.amplitude, last.period
            msg = f"limit cycle: amplitude {amp:.4g} m, period {per:.4g} s"
            level: Literal["OK", "WARN"] = "WARN"
        else:
            msg = "no limit cycle"
            level = "OK"
        if pred.state == "ok":
            msg += (f"; predicted {pred.amplitude:.4g} m, {pred.period:.4g} s "
                    f"({'stable' if pred.stable else 'unstable'}, {pred.method})")
        elif pred.state == "none":
            msg += "; none predicted"
        return MonitorStatus(level=level, message=msg, samples=self._samples,
                             last_stamp_ns=self._last_ns, detected=detected, measured=meas,
                             predicted=pred, revision=self._revision)


_MISSING = object()


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else "nan"
    return str(v)


def status_key_values(status: MonitorStatus) -> dict[str, str]:
    """The diagnostic key/values of a status (what the node publishes, what analyze compares).

    Floats are written with ``repr`` (round-trip exact), NaN as ``nan``, booleans as
    ``true``/``false``.
    """
    m, p = status.measured, status.predicted
    kv: dict[str, Any] = {
        "samples": status.samples,
        "last_stamp_ns": status.last_stamp_ns if status.last_stamp_ns is not None else "",
        "detected": status.detected,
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
        "predicted_stability": ("" if p.stable is None else "stable" if p.stable else "unstable"),
        "predicted_method": p.method,
        "predicted_reliability": ("" if p.reliable is None
                                  else "reliable" if p.reliable else "unreliable"),
        "predicted_count": p.count,
        "predicted_reason": p.reason,
        "predicted_closest_amplitude": p.closest_amplitude,
        "predicted_closest_omega": p.closest_omega,
        "predicted_closest_residual": p.closest_residual,
    }
    # (No revision numbers here: online and offline cores count parameter updates differently,
    # and lcsim analyze compares every key both sides publish.)
    return {k: _fmt(v) for k, v in kv.items()}
