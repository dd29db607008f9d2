# python-control's documented describing-function example: H(s) = 8/(s^3 + 2 s^2 + 2 s + 1) in
# negative feedback with a unit saturation; the DF predicts a stable limit cycle at
# A ~ 3.344, omega ~ 1.414 rad/s. No mass/PID loop: only `lcsim predict` uses it.
/**/plant:
  ros__parameters:
    mass: 1.0
    friction:
      model: coulomb
      F_c: 0.0
lcsim:
  ros__parameters:
    duration: 60.0
    description: "Textbook describing-function case (python-control's example): 8/(s^3+2s^2+2s+1) with a unit saturation; no mass/PID loop (lcsim predict only)."
    linear_plant:
      num: [8.0]
      den: [1.0, 2.0, 2.0, 1.0]
    nonlinearity:
      model: saturation
      limit: 1.0
    box:
      amplitude: [1.0, 10.0]
      omega: [0.5, 3.0]
