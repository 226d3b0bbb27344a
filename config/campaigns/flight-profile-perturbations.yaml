# The flight profile against the paper's and the baselines under random perturbations over
# the ranges of the flight-profile issue (each at once, drawn per sample): delay 0-60 ms,
# motor time constant 0-60 ms, mass 0.7-1.5 x, inertia 0.6-1.8 x, steady wind up to 8 m/s,
# gusts up to 2 m/s, sensor noise on or off, motor 3 limited to 2700-4500 RPM, a start
# attitude up to +-4 deg roll and pitch, +-10 deg yaw. 2000 samples x 2 references x 4
# controllers = 16 000 flights of 40 s.
name: flight-profile-perturbations
seed: 17
samples: 2000
duration_s: 40
rms_after_s: 10
survival_tilt_deg: 60
references:
  - step: {axis: x, size_m: 10, altitude_m: 10}
  - helix: {}
controllers:
  - {name: flight, profile: flight}
  - {name: paper, profile: paper}
  - {name: pid, profile: flight, controller: pid}
  - {name: backstepping, profile: flight, controller: backstepping}
parameters:
  input_delay_s: {uniform: [0.0, 0.06]}
  motor_time_constant_s: {uniform: [0.0, 0.06]}
  mass_scale: {uniform: [0.7, 1.5]}
  inertia_scale: {log_uniform: [0.6, 1.8]}
  wind_x_m_s: {uniform: [-8.0, 8.0]}
  wind_y_m_s: {uniform: [-8.0, 8.0]}
  gust_std_m_s: {uniform: [0.0, 2.0]}
  noise_scale: {choice: [0.0, 1.0]}
  motor3_max_rpm: {uniform: [2700.0, 4500.0]}
  roll_deg: {uniform: [-4.0, 4.0]}
  pitch_deg: {uniform: [-4.0, 4.0]}
  yaw_deg: {uniform: [-10.0, 10.0]}
