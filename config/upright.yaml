# Scenario 1 of the paper (section 4): from hanging to the upright position.
# Start at Euler 1-2-3 (-180, 10, 10) deg at rest, command p = 0.
# A ROS params file: `--ros-args --params-file config/upright.yaml` on each node.
/**:
  ros__parameters:
    use_sim_time: true
    dt: 0.001                            # integration / control step [s]
    plot_period: 10                      # plot-only topics every 10 steps (1 = every step)
    command_batch: 10                    # the reference sends 10 steps of commands at a time
    # Physical constants (plant and controller's model), after [13] of the paper.
    model:
      mass: 30.5                         # m [kg]
      inertia: [5.3, 0.0, 0.0,           # J_b [kg m^2], row-major
                0.0, 9.5, 0.0,
                0.0, 0.0, 14.5]
      r_cm: [0.0, 0.0, 0.22]             # centre of mass, body frame [m]
      gravity: 9.81                      # [m/s^2]

plant:
  ros__parameters:
    integrator: euler                    # euler (as in the paper) | rk4
    duration: 20.0                       # [s] of sim time
    mode: lockstep                       # lockstep | realtime
    torque_timeout: 5.0                  # lockstep: wall s to wait before zero torque
    clock_period: 10                     # /clock every 10 steps (sim-time clocks, logs)
    initial:
      euler123_deg: [-180.0, 10.0, 10.0]
      rate: [0.0, 0.0, 0.0]              # [rad/s]
    disturbance:                         # d_b,i = amplitude_i sin(2 pi f t + phase_i)
      amplitude: [0.1, 0.1, 0.1]         # [N m]
      frequency: 0.5                     # [Hz]
      phase: [0.0, 0.0, 0.0]             # [rad]
    perturbation:
      inertia_about: pivot               # model.inertia about the pivot (eq. 8) | centroid

controller:
  ros__parameters:
    controller: gptsmc                   # gptsmc | gsmc | gfntsmc
    gptsmc:
      T_c: 4.0                           # predefined time [s]
      p1: 0.45
      T: 0.8                             # [s]
      kappa: 0.2232                      # |d| + 0.05 = |(0.1, 0.1, 0.1)| + 0.05
      epsilon: 0.001                     # sign(s) ~ s / (|s| + epsilon)
      variant: consistent                # consistent (chain rule) | printed (eq. 32 as printed)
      delta: 1.0e-6                      # g_p1 regularization, 0 = exact law (README)
    gsmc:
      c: 1.5                             # [1/s]
      lam: 2.5                           # [1/s]
      kappa: 0.2232
      epsilon: 0.001
    gfntsmc:
      k1: 1.0
      k2: 1.0
      gamma1: 2.0
      gamma2: 1.5
      lam: 2.5                           # [1/s]
      kappa: 0.2232
      epsilon: 0.001

reference:
  ros__parameters:
    shape: constant                      # constant | sinusoid
    constant:
      p: [0.0, 0.0, 0.0]                 # commanded MRP: upright
