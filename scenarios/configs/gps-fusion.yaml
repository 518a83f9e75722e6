# gps-fusion: ch. 3 (Figs. 3-1 to 3-13) with the 2-sliding-mode loop of
# 4.3.1. Defaults live in scenarios/gps_fusion.py (GpsFusionConfig); these
# are the ones a user most often changes.
duration: 300.0
seed: 0
feedback: ekf            # ekf|pf|bias_ekf|truth: the estimate closing the loop
reference:
  shape: spiral
  altitude: 3.0          # "a constant altitude of 3m", 3.2.2
  radius: 1.0            # starting radius [m]
  spiral_growth: 0.5     # radius added per turn [m]
  period: 30.0           # one turn [s]
  ramp_time: 5.0
controller:
  law: twisting          # twisting|super_twisting
  vertical: external     # the embedded PD holds z (ch. 2.1.1)
  twisting:
    k1: [2.0, 2.0, 2.0]  # Table 4.1
    k2: [3.0, 3.0, 3.0]  # Table 4.1 has 25 for the AR.Drone (see module doc)
    r1: 3.5              # > r2 + a, (4.17)
    r2: 1.6              # > a = max|w|/m = 1.45 m/s^2
    epsilon: 0.5         # Table 4.1, (4.28)
wind:
  max_force: 2.0         # |w| bound [N]
  gust_amplitude: 1.2    # [N]
gps:
  error_source: synthetic  # synthetic|csv|nmea (path: file, nmea_origin)
  drift_std: 5.0         # [m]
  drift_tau_s: 120.0     # [s]
dropout:
  period_s: 100.0        # the thesis's loss every 100 s
  duration_s: 5.0
  random_rate_hz: 0.006666666666666667  # one random outage per 150 s
  random_mean_s: 3.0
fusion:
  rate_hz: 50.0          # filter rate (100 works, ~40 % slower)
  gps_between_fixes: dead_reckoning  # (3.15) | skip
pf:
  particles: 100         # N_p, 3.3.1
  resample_threshold: 10.0  # N_th
  gps_likelihood: gaussian  # gaussian (3.20) | student_t
  state: translational   # translational (attitude from the IMU) | full (3.11)
  roughening: 0.0        # Gordon jitter after resampling; 0 = thesis PF
