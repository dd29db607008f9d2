# The classic hunting example of Canudas de Wit, Olsson, Astrom & Lischinsky (1995): LuGre with
# sigma0 = 1e5 N/m, sigma1 = sqrt(1e5) N s/m, sigma2 = 0.4 N s/m, F_c = 1 N, F_s = 1.5 N,
# v_s = 0.001 m/s, under the same PID (p=3, i=4, d=6) and a unit mass.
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
      sigma0: 100000.0
      sigma1: 316.22776601683796
      sigma2: 0.4
      F_c: 1.0
      F_s: 1.5
      v_s: 0.001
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
    description: "Canudas de Wit et al. (1995) LuGre hunting example under PID p=3, i=4, d=6."
