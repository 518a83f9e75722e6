# tracking: defaults of TrackingConfig (`tracking` configuration.)
# Copy, edit and pass with --config FILE; any key can also be --set.
duration: 60.0
seed: 0
reference:
  shape: lemniscate
  center:
  - 0.0
  - 0.0
  altitude: 1.0
  radius: 1.0
  size: 3.0
  period: 20.0
  spiral_growth: 0.5
  rotation: 0.0
  ramp_time: 4.0
  start_time: 0.0
  segment_time: 3.0
  dwell_time: 4.0
  waypoints:
  - - 0.0
    - 0.0
    - 1.0
  loop: true
drone:
  mass: 0.42
  inertia:
  - 0.0022
  - 0.0029
  - 0.0048
  arm_length: 0.18
  gravity: 9.81
  euler_angle_max: 0.21
  control_vz_max: 0.7
  control_yaw: 1.75
  altitude_max: 3.0
  command_period: 0.01
  substeps: 2
  attitude_frequency: 12.0
  attitude_damping: 0.9
  yaw_rate_time_constant: 0.1
  vz_time_constant: 0.25
  max_thrust_to_weight: 2.0
  ground: true
controller:
  k_px: 2.0
  k_py: 2.0
  k_dx: 2.5
  k_dy: 2.5
  k_pz: 1.5
  k_dz: 0.0
  k_ppsi: 1.5
  k_dpsi: 0.0
  psi_d: 0.0
  gravity: 9.81
  max_tilt: 0.52
  period: 0.01
log_period: 0.01
settle_time: 5.0
