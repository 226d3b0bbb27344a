# The flight-profile robustness study (`offboard-sim experiment margins`) as a campaign: the
# 10 m x step (from a hover at 10 m) and the paper's helix, 40 s each, flown over a grid of
# true input delay x true motor time constant (0..200 ms each), by
#   flight        the flight profile with its fixed estimates (what a user gets untuned),
#   flight-truth  the flight profile with its delay and lag estimates set to the truth
#                 (the margins study's flight-1.0x),
#   paper         the paper's profile (rho = 0.01, N = 70, no compensation).
# Survival as in the study: finite, roll and pitch under 60 deg, altitude within 50 m.
# `offboard-sim campaign config/campaigns/flight-profile.yaml --out /tmp/flight-profile`
# draws the survival map of the three over (delay, lag); the margins study's single-axis
# margins are the map's bottom row and left column. 726 flights.
name: flight-profile-robustness
seed: 16
samples: 121
duration_s: 40
rms_after_s: 10
survival_tilt_deg: 60
chunk_flights: 66
references:
  - step: {axis: x, size_m: 10, altitude_m: 10}
  - helix: {radius_m: 2, omega_rad_s: 0.2, climb_rate_m_s: 0.2}
controllers:
  - {name: flight, profile: flight}
  - {name: flight-truth, profile: flight, estimates: truth}
  - {name: paper, profile: paper}
parameters:
  input_delay_s: {grid: {from: 0.0, to: 0.2, count: 11}}
  motor_time_constant_s: {grid: {from: 0.0, to: 0.2, count: 11}}
