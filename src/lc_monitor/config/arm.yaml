# A small 4-joint revolute arm (base, shoulder, elbow, wrist), one plant node and one PID node for
# all joints: units rad, rad/s, N m; `mass` is each joint's inertia at the joint output [kg m^2].
# The joints are independent loops (no dynamic coupling is modelled) sharing one control period,
# one substep and one clock. Exactly one joint hunts: the elbow. `lcsim simulate --scenario arm
# --joint elbow` (any joint) is the in-process reference of that joint's trajectory in a DDS run.
#
# Why the others never cycle (not judged from a short run: each claim below is a property of the
# loop; 40 s is also > 50 time constants of each of them, checked by simulation):
# - base and shoulder: PD only (i = 0) with memoryless friction (F(v) v >= 0). With e = r - x,
#   V = J v^2 / 2 + p e^2 / 2 - f_ext x has dV/dt = -d v^2 - F(v) v <= 0 for the continuous loop
#   (the 5 ms sampled loop is close to it: sqrt(p/J) T < 0.1), so each joint comes to rest, inside
#   the stiction band |p e + f_ext| <= F_s: a steady error, no cycle (no integrator to wind up).
# - wrist: viscous friction only (lubricated, Coulomb part negligible): the loop is linear,
#   J s^3 + (d + b) s^2 + p s + i with (d + b) p = 100 > J i = 3 (Routh-Hurwitz), so it converges
#   to the setpoint exactly; a linear stable loop has no limit cycle.
# - elbow: PID with integral action on a LuGre contact with stiction (F_s = 1.5 F_c, Stribeck
#   velocity 2 mrad/s): the integrator winds up while the joint sticks, the joint breaks away,
#   friction drops and it overshoots: hunting, about 5.5 mrad amplitude and a 2.7 s period, ~14
#   cycles in the 40 s run. (canudas1995 scaled: torque x2, time x0.1, angle x0.1 of its metres.)
/**/plant:
  ros__parameters:
    joints: [base, shoulder, elbow, wrist]
    control_period: 0.005
    joint_type: revolute
    x0: 0.0
    v0: 0.0
    base:
      mass: 1.8                 # kg m^2
      friction: {model: stribeck, F_c: 5.0, F_s: 7.0, v_s: 0.02, sigma: 4.0}
    shoulder:
      mass: 2.5
      external_force: -15.0     # N m: the gravity load at the held posture
      friction: {model: coulomb, F_c: 6.0, sigma: 5.0}
    elbow:
      mass: 0.2
      friction: {model: lugre, sigma0: 100000.0, sigma1: 141.0, sigma2: 0.8, F_c: 2.0,
                 F_s: 3.0, v_s: 0.002}
    wrist:
      mass: 0.05
      friction: {model: coulomb, F_c: 0.0, sigma: 1.5}
/**/pid:
  ros__parameters:
    joints: [base, shoulder, elbow, wrist]
    antiwindup_strategy: none
    derivative_on: measurement
    base: {p: 600.0, i: 0.0, d: 80.0, setpoint: 0.8}
    shoulder: {p: 900.0, i: 0.0, d: 110.0, setpoint: 0.6}
    elbow: {p: 60.0, i: 800.0, d: 12.0, setpoint: 0.5}
    wrist: {p: 40.0, i: 60.0, d: 1.0, setpoint: -0.4}
/**/monitor:
  ros__parameters:
    joints: []                  # every joint in joint_states
lcsim:
  ros__parameters:
    duration: 40.0
    description: "4-joint revolute arm: the elbow (PID + LuGre stiction) hunts; base and shoulder (PD) stop in their stiction band, the viscous wrist converges."
