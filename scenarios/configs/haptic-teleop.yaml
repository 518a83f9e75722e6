# haptic-teleop: 4.4 and 4.5.2 (Figs. 4-9 to 4-11). Defaults live in
# scenarios/haptic_teleop.py (HapticTeleopConfig); these are the ones a user
# most often changes. Any key can also be --set, e.g. --set feedback=false.
duration: 28.0
feedback: true          # false: no repulsive force (the crash it prevents)
start: [0.0, 0.0, 1.0]  # hovering start [m]
wall:
  face_x: 2.5           # the frontal wall's face [m]
  width: 4.0
  height: 2.5
haptic:                 # (4.26)-(4.27), Table 4.1 (units: see systems/controllers/haptic.py)
  k_pitch: 14.3         # handle x -> theta_d [rad/m] (thesis k_hy)
  k_roll: 12.7          # handle y -> phi_d [rad/m] (thesis k_hx)
  k_climb: 18.2         # handle z -> zdot_d [(m/s)/m] (thesis k_hz)
  k_p: [100.0, 100.0, 100.0]  # [N/m]
  k_d: [5.0, 5.0, 5.0]  # [N s/m] (Table 4.1's 500 per 10 ms tick)
  h_rep: 2.0            # [N m^3]
  safe_distance: 5.0    # d_s [m]
device:                 # Novint Falcon, 2.2.3
  workspace: 0.10       # [m]
  max_force: 8.9        # [N]
  resolution_dpi: 400.0
pilot:
  arm_stiffness: 50.0   # [N/m]
  arm_damping: 3.0      # [N s/m]
  reaction_delay: 0.2   # [s]
  reach: 0.08           # farthest intended hand point [m]
  intent:               # from `start` on, fly to `target` at up to `speed`
  - {start: 0.0, target: [0.0, 0.0, 1.0], speed: 0.5}
  - {start: 1.0, target: [3.5, 0.0, 1.0], speed: 0.3}   # slow attempt
  - {start: 7.0, target: [0.5, 0.0, 1.0], speed: 0.6}
  - {start: 9.0, target: [3.5, 0.0, 1.0], speed: 0.4}   # slow attempt
  - {start: 14.0, target: [0.5, 0.0, 1.0], speed: 0.6}
  - {start: 16.0, target: [3.5, 0.0, 1.0], speed: 0.5}  # slow attempt
  - {start: 20.0, target: [0.5, 0.0, 1.0], speed: 0.6}
  - {start: 22.0, target: [4.5, 0.0, 1.0], speed: 1.2}  # the fast one
  - {start: 26.0, target: [0.5, 0.0, 1.0], speed: 0.6}
obstacle:
  source: "true"        # true: the true wall distance; vision: (4.22) on the SLAM map (~0.5-1x real time)
  rate: 30.0            # [Hz]
