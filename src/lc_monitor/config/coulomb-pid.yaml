# The same PID loop with pure Coulomb friction (F_s = F_c, no Stribeck dip): the integral action
# overcomes Coulomb friction and the loop converges; no sustained cycle.
/**/plant:
  ros__parameters:
    mass: 1.0
    control_period: 0.005
    external_force: 0.0
    x0: 0.0
    v0: 0.0
    joint_name: joint1
    friction:
      model: coulomb
      F_c: 1.0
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
    duration: 60.0
    description: "The paper's PID loop with pure Coulomb friction (converges)."
