# Tuned by: pendulum3d study tune --controller gptsmc --scenario upright --settle-within 4 --saturation 60 --fraction 0.445 --n 1000 --search-n 64 --generations 8 --popsize 5 --seed 0 --workers 1 --no-progress --json results/study/tune-upright-u60.json --out results/study/tune/upright-u60.yaml
# 0.662 of 1000 seeded starts settle within 4 s (the scenario's own gains: 0.445).
/**:
  ros__parameters:
    use_sim_time: true
    dt: 0.001
    plot_period: 10
    command_batch: 10
    model:
      mass: 30.5
      inertia: [5.3, 0.0, 0.0, 0.0, 9.5, 0.0, 0.0, 0.0, 14.5]
      r_cm: [0.0, 0.0, 0.22]
      gravity: 9.81
plant:
  ros__parameters:
    integrator: euler
    duration: 20.0
    mode: lockstep
    torque_timeout: 5.0
    clock_period: 10
    initial:
      euler123_deg: [-180.0, 10.0, 10.0]
      rate: [0.0, 0.0, 0.0]
    disturbance:
      amplitude: [0.1, 0.1, 0.1]
      frequency: 0.5
      phase: [0.0, 0.0, 0.0]
    perturbation: {inertia_about: pivot, saturation: 60.0}
controller:
  ros__parameters:
    controller: gptsmc
    gptsmc: {T_c: 1.4365629094343655, p1: 0.48216425421011977, T: 1.067409767572207,
      kappa: 3.1484892164279903, epsilon: 0.0021503329254737415, variant: consistent,
      delta: 0.0006796328795590484}
    gsmc: {c: 1.5, lam: 2.5, kappa: 0.2232, epsilon: 0.001}
    gfntsmc: {k1: 1.0, k2: 1.0, gamma1: 2.0, gamma2: 1.5, lam: 2.5, kappa: 0.2232,
      epsilon: 0.001}
reference:
  ros__parameters:
    shape: constant
    constant:
      p: [0.0, 0.0, 0.0]
