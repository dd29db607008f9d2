# The paper's loop with LuGre carrying the same F_s, F_c, v_s. Mapping of the pre-slide:
# sigma0 = pi*F_s/(2*Z_b) = 1570.8 N/m, the initial (small-displacement) stiffness of the paper
# model's sine branches, so both models have the same stiffness while stuck; sigma1 = the paper's
# sigma = 100 N s/m (we read sigma as pre-slide damping, see docs/ARCHITECTURE.md); sigma2 = 0
# (the paper model has no viscous term in gross sliding).
/**/plant:
  ros__parameters:
    mass: 1.0
    control_period: 0.005
    external_force: 0.0
    x0: 0.0
    v0: 0.0
    joint_name: joint1
    friction:
      model: lugre
      sigma0: 1570.7963267948965
      sigma1: 100.0
      sigma2: 0.0
      F_c: 0.6
      F_s: 1.0
      v_s: 0.01
/**/pid:
  ros__parameters:
    p: 3.0
    i: 4.0
    d: 6.0
    setpoint: 1.0
    antiwindup_strategy: none
    derivative_on: measurement
/**/monitor:
  ros__parameters:
    joint_name: joint1
lcsim:
  ros__parameters:
    duration: 200.0
    description: "The paper's PID loop with LuGre (same F_s, F_c, v_s; sigma0 = pi F_s / (2 Z_b), sigma1 = sigma)."
