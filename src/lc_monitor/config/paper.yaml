# The reference paper's loop: unit mass, PID p=3, d=6, i=4 (derivative on measurement, i.e. the
# paper's u = -Kv x' - Kp (x - x_ref) - Ki int(x - x_ref)), x_ref = 1 m, with the paper's
# hysteretic friction model (non-local memory) and its printed parameters.
# sigma is undefined in the paper; we read it as the pre-slide damping [N s/m] (the analogue of
# LuGre's sigma1); see docs/ARCHITECTURE.md for why.
/**/plant:
  ros__parameters:
    mass: 1.0
    control_period: 0.005
    external_force: 0.0
    x0: 0.0
    v0: 0.0
    joint_name: joint1
    friction:
      model: paper
      F_s: 1.0
      F_c: 0.6
      Z_b: 0.001
      v_s: 0.01
      sigma: 100.0
      tau: 0.002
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
    description: "The paper's PID loop with its hysteretic friction model (Z_b=1 mm, F_s=1 N, F_c=0.6 N)."
