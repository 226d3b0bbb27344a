# The paper's vehicle (Fig. 1) and tuning (sections 4-5). Every key is optional: a missing
# key takes the built-in default, which is the value written here. Unknown keys are refused.

vehicle:
  mass_kg: 4.0
  gravity_m_s2: 9.81
  inertia_kg_m2: [0.033, 0.033, 0.066]     # Ixx, Iyy, Izz
  arm_length_m: 0.5                        # L, half wingspan
  thrust_coefficient_n_s2: 2.64e-4         # b: rotor thrust = b W^2
  drag_coefficient_n_m_s2: 7.5e-7          # d: rotor reaction torque = d W^2
  motor_min_rpm: [0, 0, 0, 0]              # motors 1 front, 2 right, 3 rear, 4 left
  motor_max_rpm: [4500, 4500, 4500, 4500]

mpc:
  period_s: 0.05                           # Ts
  prediction_horizon: 70                   # N
  control_horizon: 5                       # M
  output_weights: [1, 1, 1, 0, 0, 10]      # mu for [x, y, z, roll, pitch, yaw]
  input_weights: [0.01, 0.01, 0.01, 0.01]  # rho
  output_constraints:                      # the "fictitious" bands (deg for angles, m for x/y/z)
    - {output: roll, min: -5.0, max: 5.0}
    - {output: pitch, min: -5.0, max: 5.0}
  prediction_model: derived                # derived (linearised here) | paper (eq. 4 as printed)
  hover_altitude_m: 10.0
  slack_weight: 10000.0                    # relaxed QP: quadratic weight on the slack
  slack_linear_weight: 1000.0              # relaxed QP: linear (exact-penalty) weight
  max_shifted_ticks: 4                     # ticks of the last plan before the LQR fallback

solver:
  backend: daqp                            # daqp (persistent fast path) | any qpsolvers name
  primal_tolerance: 1.0e-6
  iteration_limit: 1000
  deadline_s: 0.025

controller: mpc                            # mpc | pid | backstepping
