# Tuned by: pendulum3d study tune --controller gptsmc --scenario tracking --settle-within 2 --fraction 1 --n 1000 --search-n 64 --generations 6 --popsize 5 --seed 0 --workers 1 --no-progress --json results/study/tune-tracking-2s.json --out results/study/tune/tracking-2s.yaml
# 1.000 of 1000 seeded starts settle within 2 s (with the gains of the scenario file: 0.147).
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
      euler123_deg: [-25.0, -35.0, 25.0]
      rate: [0.0, 0.0, 0.0]
    disturbance:
      amplitude: [0.1, 0.1, 0.1]
      frequency: 0.5
      phase: [0.0, 0.0, 0.0]
    perturbation: {inertia_about: pivot}
controller:
  ros__parameters:
    controller: gptsmc
    gptsmc: {T_c: 0.780892712950162, p1: 0.054085158222607926, T: 0.09732336471104132,
      kappa: 2.643237084282598, epsilon: 0.003947091803115651, variant: consistent,
      delta: 1.0711442033302083e-07}
    gsmc: {c: 1.5, lam: 2.5, kappa: 0.2232, epsilon: 0.001}
    gfntsmc: {k1: 1.0, k2: 1.0, gamma1: 2.0, gamma2: 1.5, lam: 2.5, kappa: 0.2232,
      epsilon: 0.001}
reference:
  ros__parameters:
    shape: sinusoid
    sinusoid:
      amplitude: [0.1, 0.1, 0.1]
      frequency: [0.5, 0.6, 0.4]
      phase: [0.0, 0.0, 0.0]
      offset: [0.0, 0.0, 0.0]
