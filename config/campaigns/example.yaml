# A small campaign to try: 40 perturbed vehicles, each flown on the 10 m x step and the helix
# by the flight profile's MPC and by the paper's, 160 flights of 10 s (about a minute on
# one core). `offboard-sim campaign config/campaigns/example.yaml --out /tmp/example`.
name: example
seed: 1
samples: 40
duration_s: 10
rms_after_s: 5
survival_tilt_deg: 60
references:
  - step: {axis: x, size_m: 10, altitude_m: 10}
  - helix: {radius_m: 2, omega_rad_s: 0.2, climb_rate_m_s: 0.2}
controllers:
  - {name: flight, profile: flight}
  - {name: paper, profile: paper}
parameters:
  input_delay_s: {uniform: [0.0, 0.04]}
  motor_time_constant_s: {uniform: [0.0, 0.04]}
  mass_scale: {normal: [1.0, 0.1]}
  inertia_scale: {log_uniform: [0.8, 1.25]}
  wind_x_m_s: {uniform: [-4.0, 4.0]}
  gust_std_m_s: {choice: [0.0, 1.0]}
  noise_scale: {choice: [0.0, 1.0]}
