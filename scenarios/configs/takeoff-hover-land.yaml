# takeoff-hover-land: defaults of TakeoffConfig (`takeoff-hover-land` configuration.)
# Copy, edit and pass with --config FILE; any key can also be --set.
duration: 30.0
seed: 0
quadrotor:
  mass: 1.38
  inertia:
  - 0.016
  - 0.016
  - 0.03
  arm_length: 0.225
  k_m: 1.2e-05
  b: 0.016
  gravity: 9.81
  ground: true
  ground_time_constant: 0.02
  ground_penalty_frequency: 300.0
attitude:
  k_p_att: 3.6
  k_d_att: 0.384
  k_p_psi: 1.08
  k_d_psi: 0.324
  k_p_z: 4.0
  k_d_z: 3.6
  max_thrust_to_weight: 2.0
  max_tilt_compensation: 2.0
  period: 0.006666666666666667
flight_modes:
  takeoff_time: 1.0
  land_time: 20.0
  hover_altitude: 1.5
  climb_rate: 0.5
  descent_rate: 0.4
  flare_rate: 0.15
  flare_height: 0.4
  touchdown_height: 0.01
  landed_setpoint: -0.3
  period: 0.01
physics_step: 0.0033333333333333335
log_period: 0.01
