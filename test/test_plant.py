"""Plant (mass + friction) against independent truths: statics, analytic sliding, energy, LC."""

from __future__ import annotations

import math

import numpy as np
import pytest

from friction_plant.models import MODEL_NAMES, make_model
from friction_plant.plant import DEFAULT_SUBSTEP, Plant, PlantParams, plant_from_parameters

TC = 0.005  # control period used throughout


def _ramp_and_hold(plant, u_final, t_ramp, t_hold):
    xs = []
    n_r, n_h = round(t_ramp / TC), round(t_hold / TC)
    for k in range(n_r + n_h):
        u = u_final * min(1.0, (k + 1) / n_r)
        xs.append(plant.step(u, TC).x)
    return np.array(xs)


# ---------------------------------------------------------------------------- stick and slip
@pytest.mark.parametrize("name", ["coulomb", "stribeck", "karnopp"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_static_models_stay_exactly_stuck_below_breakaway(name, sign):
    f = make_model(name)
    plant = Plant(PlantParams(mass=1.0), f)
    u = sign * 0.999 * f.breakaway_force
    for _ in range(100):
        s = plant.step(u, TC)
        assert s.x == 0.0 and s.v == 0.0
        assert s.friction_force == u  # the reaction equals the applied force: no creep


@pytest.mark.parametrize("mass", [0.5, 2.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_coulomb_breaks_away_and_slides_with_the_analytic_motion(mass, sign):
    F_c = 0.8
    u = sign * 1.25 * F_c
    plant = Plant(PlantParams(mass=mass), make_model("coulomb", F_c=F_c))
    T = 0.4
    for _ in range(round(T / TC)):
        s = plant.step(u, TC)
    a = (u - sign * F_c) / mass  # constant acceleration from rest
    assert s.v == pytest.approx(a * T, rel=1e-12)
    assert s.x == pytest.approx(0.5 * a * T * T, rel=1e-9)
    assert s.friction_force == pytest.approx(sign * F_c, rel=1e-14)


@pytest.mark.parametrize("name", ["stribeck", "karnopp", "lugre", "gms", "paper"])
def test_breakaway_just_above_stiction_slides(name):
    f = make_model(name)
    plant = Plant(PlantParams(mass=1.0), f)
    xs = _ramp_and_hold(plant, 1.05 * f.breakaway_force, 0.5, 1.5)
    # far beyond any pre-slide range and still accelerating away
    assert xs[-1] > 10 * max(f.params.get("Z_b", 0.0), f.breakaway_force / 1e5)
    assert plant.state.v > 0.0


def _gms_quasi_static(p, u):
    """x where the elements, each linear up to its slip limit alpha_i F_s, carry u (bisection)."""
    n = int(p["N"])
    lo, hi = 0.0, 1.0
    for _ in range(200):
        x = 0.5 * (lo + hi)
        f = sum(min(p[f"k_{i}"] * x, p[f"alpha_{i}"] * p["F_s"]) for i in range(n))
        lo, hi = (x, hi) if f < u else (lo, x)
    return x


_QUASI_STATIC = {
    # LuGre at v << v_s: dz/dx = 1 - sigma0 z / F_s, so x = -(F_s/sigma0) ln(1 - u/F_s)
    "lugre": lambda p, u: -p["F_s"] / p["sigma0"] * math.log(1.0 - u / p["F_s"]),
    "gms": _gms_quasi_static,
    # virgin branch F_s sin(x/Z_b pi/2)
    "paper": lambda p, u: 2.0 * p["Z_b"] / math.pi * math.asin(u / p["F_s"]),
}


@pytest.mark.parametrize("name", sorted(_QUASI_STATIC))
@pytest.mark.parametrize("level", [0.5, 0.9])
def test_dynamic_models_hold_below_breakaway_without_creep(name, level):
    f = make_model(name)
    plant = Plant(PlantParams(mass=1.0), f)
    u = level * f.breakaway_force
    xs = _ramp_and_hold(plant, u, 4.0, 2.0)  # slow: LuGre's slip grows with the ramp rate
    x_eq = _QUASI_STATIC[name](f.params, u)
    assert xs[-1] == pytest.approx(x_eq, rel=0.02)  # the quasi-static pre-slide displacement
    assert np.max(np.abs(xs)) <= 1.1 * x_eq  # no overshoot out of the pre-slide range
    tail = xs[-round(1.0 / TC) :]
    assert np.ptp(tail) < 1e-3 * x_eq  # held: no creep over the last second
    if name == "paper":
        assert np.max(np.abs(xs)) < f.params["Z_b"]


def test_dahl_undamped_preslide_ringing_ratchets_identically_at_half_the_substep():
    # Dahl has no micro-damping, so the mass rings on the bristle spring and the non-closing
    # minor loops ratchet it forward: a property of the model, not of the integrator.
    f = make_model("dahl")
    a = _ramp_and_hold(Plant(PlantParams(mass=1.0), f), 0.9, 1.0, 2.0)
    b = _ramp_and_hold(Plant(PlantParams(mass=1.0, substep=DEFAULT_SUBSTEP / 2), f), 0.9, 1.0, 2.0)
    assert a[-1] > 2.0 * f.params["F_c"] / f.params["sigma0"]
    assert a[-1] == pytest.approx(b[-1], rel=1e-3)


def _paper_breakaway(rate):
    f = make_model("paper")
    plant = Plant(PlantParams(mass=1.0), f)
    u = 0.0
    while u < 0.95:  # quickly to 95 %, then the slow ramp
        u += 0.5 * TC
        plant.step(u, TC)
    while u < 1.5:
        u += rate * TC
        plant.step(u, TC)
        if f.describe_state(plant._fs)["sliding"]:
            return u
    raise AssertionError("no breakaway")


def test_paper_breakaway_force_tends_to_stiction_on_slow_ramps():
    # the pre-slide damping sigma v holds a little more than F_s on a ramp, in proportion to
    # the ramp rate; the quasi-static limit is F_s
    b1 = _paper_breakaway(0.01)
    b2 = _paper_breakaway(0.0005)
    assert 1.0 < b2 < b1
    assert b2 == pytest.approx(1.0, rel=2e-3)


def test_stick_slip_without_chatter_under_a_sinusoidal_force():
    f = make_model("stribeck", F_c=1.0, F_s=1.5, v_s=1e-3, sigma=0.1)
    plant = Plant(PlantParams(mass=1.0), f)
    n_per = 400  # 2 s period
    stuck = []
    for k in range(5 * n_per):
        u = 2.0 * math.sin(2 * math.pi * k / n_per)
        s = plant.step(u, TC)
        stuck.append(s.v == 0.0)
        if s.v == 0.0:
            assert abs(s.friction_force) <= f.breakaway_force
    stuck = np.array(stuck)
    transitions = int(np.sum(stuck[1:] != stuck[:-1]))
    # per period: stop once per half cycle and break away once: about 4 transitions, never more
    assert 2 * 5 <= transitions <= 4 * 5 + 1


def test_karnopp_sticks_inside_its_band_and_counts_the_lost_kinetic_energy():
    f = make_model("karnopp", Dv=1e-2)
    plant = Plant(PlantParams(mass=1.0), f, v0=0.3)
    for _ in range(200):
        s = plant.step(0.0, TC)
    assert s.v == 0.0
    assert s.dissipated == pytest.approx(0.5 * 0.3**2, rel=1e-12)


# --------------------------------------------------------------------------------- energy
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_energy_balance_on_a_viscous_coulomb_slide_matches_the_analytic_solution(sign):
    m, F_c, c, u = 1.5, 0.7, 2.0, sign * 2.1
    plant = Plant(PlantParams(mass=m), make_model("coulomb", F_c=F_c, sigma=c))
    T = 1.0
    for _ in range(round(T / TC)):
        s = plant.step(u, TC)
    # m v' = u - sign F_c - c v from rest: v = V (1 - e^{-t/T0}), V = (u - sign F_c)/c
    V, T0 = (u - sign * F_c) / c, m / c
    v = V * (1 - math.exp(-T / T0))
    x = V * (T - T0 * (1 - math.exp(-T / T0)))
    int_v2 = V**2 * (T - 2 * T0 * (1 - math.exp(-T / T0)) + 0.5 * T0 * (1 - math.exp(-2 * T / T0)))
    assert s.x == pytest.approx(x, rel=1e-6)
    assert s.kinetic == pytest.approx(0.5 * m * v * v, rel=1e-6)
    assert s.work_in == pytest.approx(u * x, rel=1e-6)
    assert s.dissipated == pytest.approx(F_c * abs(x) + c * int_v2, rel=1e-6)
    assert s.work_in == pytest.approx(s.kinetic + s.dissipated, rel=1e-12)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_energy_balance_within_1e_6_on_a_sliding_run(name):
    f = make_model(name)
    plant = Plant(PlantParams(mass=1.0, external_force=-0.2), f, v0=0.05)
    for k in range(400):
        plant.step(3.0 * f.breakaway_force * math.sin(2 * math.pi * k / 200), TC)
    s = plant.state
    stored = s.kinetic + s.potential - plant.initial_energy
    assert abs(s.work_u) > 1.0 * f.breakaway_force * 1e-3  # it did slide
    assert s.work_in == pytest.approx(stored + s.dissipated, rel=1e-6)
    assert s.dissipated > 0.0


# ---------------------------------------------------------------------- closed-loop accuracy
def _pid_loop(plant, T, p=3.0, i=4.0, d=6.0, x_ref=1.0):
    """The sampled PID u = p e + i int(e) - d v, u held over each control period."""
    n = round(T / TC)
    xs = np.empty(n)
    integ = 0.0
    s = plant.state
    for k in range(n):
        e = x_ref - s.x
        u = p * e + i * integ - d * s.v
        integ += e * TC
        s = plant.step(u, TC)
        xs[k] = s.x
    return xs


def _hunting_amplitude(substep, T=100.0):
    f = make_model(
        "lugre", sigma0=1e5, sigma1=math.sqrt(1e5), sigma2=0.4, F_c=1.0, F_s=1.5, v_s=1e-3
    )
    xs = _pid_loop(Plant(PlantParams(mass=1.0, substep=substep), f), T)
    tail = xs[len(xs) // 2 :]
    return 0.5 * float(np.ptp(tail)), tail


def test_lugre_hunting_amplitude_changes_less_than_0p1_percent_when_the_substep_halves():
    a1, tail = _hunting_amplitude(DEFAULT_SUBSTEP)
    a2, _ = _hunting_amplitude(DEFAULT_SUBSTEP / 2)
    assert a1 > 0.01  # it hunts: stick-slip about the set point, not convergence
    assert abs(tail.mean() - 1.0) < 0.05
    assert abs(a1 - a2) < 1e-3 * a2
    # and the error is second order: halving again shrinks the change about four times
    a4, _ = _hunting_amplitude(DEFAULT_SUBSTEP / 4)
    assert abs(a2 - a4) < 0.5 * abs(a1 - a2) + 1e-12 * a2


def test_determinism_and_state_vector_round_trip():
    f = make_model("paper")
    a = Plant(PlantParams(mass=1.0), f)
    b = Plant(PlantParams(mass=1.0), f)
    xa = _pid_loop(a, 5.0)
    xb = _pid_loop(b, 5.0)
    np.testing.assert_array_equal(xa, xb)
    snap = a.get_state_vector()
    assert snap.shape == (2 + f.n_state + 1,)
    ya = [a.step(0.3 * k, TC).x for k in range(50)]
    a.set_state_vector(snap)
    yb = [a.step(0.3 * k, TC).x for k in range(50)]
    assert ya == yb
    np.testing.assert_array_equal(snap[:2], [xa[-1], b.state.v])
    # without F_last the predictor restarts from the state's instantaneous force: the trajectory
    # differs only at second order in the substep
    a.set_state_vector(snap[:-1])
    yc = [a.step(0.3 * k, TC).x for k in range(50)]
    np.testing.assert_allclose(yc, ya, rtol=0, atol=1e-9)


def test_step_splits_dt_into_equal_substeps():
    f = make_model("coulomb", F_c=0.0, sigma=0.0)  # frictionless: x = u t^2 / 2 m exactly
    plant = Plant(PlantParams(mass=2.0, substep=3e-4), f)
    s = plant.step(1.0, 0.001)  # 4 substeps of 2.5e-4
    assert s.x == pytest.approx(0.25 * 0.001**2, rel=1e-12) and s.t == 0.001
    assert plant.step(1.0, 0.0) == s


# ---------------------------------------------------------------------------- bad parameters
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass": 0.0}, r"mass.*0\.0"),
        ({"mass": -1.0}, r"mass.*-1\.0"),
        ({"mass": float("nan")}, r"mass.*nan"),
        ({"mass": 1.0, "substep": 0.0}, r"substep.*0\.0"),
        ({"mass": 1.0, "substep": float("inf")}, r"substep.*inf"),
        ({"mass": 1.0, "external_force": float("nan")}, r"external_force.*nan"),
        ({"mass": "heavy"}, r"mass.*heavy"),
    ],
)
def test_bad_plant_parameters_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PlantParams(**kwargs)


def test_a_substep_too_large_for_the_contact_is_rejected():
    stiff = make_model("lugre", sigma0=1e9, sigma1=100.0)
    with pytest.raises(ValueError, match=r"substep.*5e-05"):
        Plant(PlantParams(mass=1.0, substep=5e-5), stiff)
    Plant(PlantParams(mass=1.0, substep=2e-5), stiff)  # sqrt(1e9) * 2e-5 = 0.63: accepted
    with pytest.raises(ValueError, match="substep"):
        Plant(PlantParams(mass=1e-3, substep=5e-5), make_model("coulomb", sigma=100.0))


def test_bad_step_arguments_are_rejected():
    plant = Plant(PlantParams(mass=1.0), make_model("lugre"))
    with pytest.raises(ValueError, match=r"dt.*-0\.1"):
        plant.step(0.0, -0.1)
    with pytest.raises(ValueError, match=r"u.*nan"):
        plant.step(float("nan"), TC)
    with pytest.raises(ValueError, match=r"x0.*inf"):
        Plant(PlantParams(mass=1.0), make_model("lugre"), x0=float("inf"))
    with pytest.raises(ValueError, match="length"):
        plant.set_state_vector(np.zeros(7))
    with pytest.raises(ValueError, match="friction"):
        Plant(PlantParams(mass=1.0), "lugre")  # type: ignore[arg-type]


def test_demo_helpers_measure_breakaway_and_loop_area():
    from lc_monitor.app.commands.demo import breakaway_ramp, hysteresis_loop

    r = breakaway_ramp(make_model("stribeck", F_s=1.5, F_c=1.0), 0.01, preslide=0.0)
    # exact stick: the mass leaves x = 0 on the first period with u > F_s
    assert 1.5 < r["breakaway"] <= 1.5 + 0.01 * TC + 1e-12
    assert r["x_at_0.99"] == 0.0
    F_s, Z_b, A = 1.0, 1e-3, 3e-3
    m = make_model("paper", F_s=F_s, F_c=F_s, Z_b=Z_b, sigma=0.0, tau=0.0)
    loop = hysteresis_loop(m, A, 0.39, n=8000)
    assert loop["saturated"] and loop["max_force"] == pytest.approx(F_s, abs=1e-12)
    assert loop["area"] == pytest.approx(4 * F_s * (A - 2 * Z_b + 4 * Z_b / math.pi), rel=1e-6)
    small = hysteresis_loop(make_model("paper"), 0.5e-3, 0.39, n=2000)
    assert not small["saturated"] and small["area"] > 0.0


# ---------------------------------------------------------------- plant_from_parameters
def test_plant_from_parameters_builds_the_same_plant_from_flat_or_nested_names():
    nested = {"mass": 2.0, "substep": 5e-5, "x0": 0.1, "friction": {"model": "lugre",
                                                                     "F_s": 2.0}}
    flat = {"mass": 2.0, "substep": 5e-5, "x0": 0.1, "friction.model": "lugre",
            "friction.F_s": 2.0}
    direct = Plant(PlantParams(mass=2.0, substep=5e-5), make_model("lugre", F_s=2.0), x0=0.1)
    runs = []
    for plant in (plant_from_parameters(nested), plant_from_parameters(flat), direct):
        runs.append([plant.step(1.0 + 0.5 * math.sin(k), TC).x for k in range(200)])
    assert runs[0] == runs[2] and runs[1] == runs[2]


@pytest.mark.parametrize(("params", "message"), [
    ({"mass": "heavy", "friction.model": "lugre"}, "plant.mass must be a number, got "
                                                   "plant.mass='heavy'"),
    ({"mass": [1.0], "friction.model": "lugre"}, "plant.mass must be a number"),
    ({"mass": True, "friction.model": "lugre"}, "plant.mass must be a number"),
    ({"x0": 10**400, "friction.model": "lugre"}, "plant.x0 must be finite"),
    ({"friction.model": "lugre", "friction.F_s": {"a": 1}}, "plant.friction.F_s must be a "
                                                            "number"),
    ({"friction.model": "lugre", "friction.F_c": 3.0}, "plant.friction.F_c must be <= F_s"),
    ({"friction.model": 3}, "plant.friction.model must be a string"),
    ({"mass": 1.0}, "plant.friction.model is missing"),
    ({"friction.model": "lugre", "substep": 0.1}, "plant.substep must be <= "),
    ({"friction.model": "coulomb", "substep": 1e-3, "control_period": 5e-4},
     "plant.substep must be <= plant.control_period"),
    ({"friction.model": "coulomb", "substep": 1e-12, "control_period": 5e-3},
     "5e\\+09 substeps per control period"),
])
def test_plant_from_parameters_names_the_bad_key_and_value(params, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("(", r"\(")):
        plant_from_parameters(params)


def test_the_contact_check_names_the_stiffness_it_comes_from():
    # paper model: k = pi F_s / (2 Z_b) = 1.57e3 N/m, c = sigma = 1e9: c h / m = 1e5 > 1
    with pytest.raises(ValueError, match=r"damping c=1e\+09 of the paper friction"):
        plant_from_parameters({"friction": {"model": "paper", "sigma": 1e9}})
