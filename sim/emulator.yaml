# The emulator's defaults (offboard-sim serve --emulator-config FILE). Every key is optional:
# a missing key takes the built-in default, which is the value written here. Unknown keys are
# refused, and every number has a physical range (see sim/config.py). The vehicle itself
# (mass, inertia, rotor coefficients, motor limits) comes from the flight config
# (--config); the scales below make the true vehicle differ from it. NED world, FRD body.

listen_url: udpin:127.0.0.1:14560        # udpin:HOST:PORT (0: any free port) | udpout:HOST:PORT
system_id: 1
component_id: 1
telemetry_rate_hz: 50.0                  # ATTITUDE, LOCAL_POSITION_NED (real time)
esc_rate_hz: 10.0                        # ESC_STATUS (real time)
command_timeout_s: 0.5                   # armed in offboard, no valid motor command this long:
                                         # failsafe land (a longer gap also ends the stream below)
arm_stream_s: 0.5                        # arming / DO_SET_MODE offboard need a live command stream:
                                         # valid motor commands (idle zeros while disarmed count)
                                         # with no gap > command_timeout_s for this long (PX4-like)
clock: realtime                          # realtime | lockstep (one state per mpc.period_s)
lockstep_timeout_s: 1.0                  # lockstep: advance without a command after (wall), s
lockstep_resend_s: 0.25                  # lockstep: re-send the waiting state every (wall), s
initial: hover                           # hover (the paper's 10 m, frozen until armed) | ground
initial_altitude_m: 10.0
initial_attitude_deg: [0.0, 0.0, 0.0]     # roll, pitch, yaw (FRD in NED) of the start
physics_step_s: 0.01                     # real time: plant / failsafe stabiliser step
failsafe_descent_m_s: 0.7                # command-loss failsafe: level, descend, disarm at touchdown
land_descent_m_s: 0.7                    # MAV_CMD_NAV_LAND: hold x/y, descend, disarm at touchdown
max_touchdown_speed_m_s: 1.0             # faster touchdowns are crashes: disarmed, CRASHED (until
                                         # the next accepted arm)
mass_scale: 1.0                          # true vehicle / vehicle section
inertia_scale: 1.0
thrust_scale: 1.0
drag_scale: 1.0
motor_max_rpm: null                      # true limits, e.g. [4500, 4500, 2700, 4500] (Fig. 9)
motor_failures: []                       # [motor 1..4, at_s]: from at_s that motor gives no thrust
motor_lag_s: 0.0                         # first-order motor time constant
input_delay_s: 0.0                       # e.g. 0.05: one control tick
wind_ned_m_s: [0.0, 0.0, 0.0]            # steady wind, acting through linear drag
gust_std_m_s: 0.0                        # random gusts (Gauss-Markov, seeded)
wind_drag_n_s_m: 0.3
gusts: []                                # [at_s, duration_s, fN, fE, fD, t_roll, t_pitch, t_yaw]
noise_position_m: 0.0                    # sensor noise std on the reported state
noise_velocity_m_s: 0.0
noise_angle_deg: 0.0
noise_rate_deg_s: 0.0
seed: 0
link_loss: 0.0                           # downlink (telemetry out): datagram drop probability
link_jitter_max_s: 0.0                   # downlink: uniform 0..this extra delay, order kept (real time only)
uplink_loss: 0.0                         # uplink (commands in): the same
uplink_jitter_max_s: 0.0
link_seed: 0                             # seed of the link-fault draws (uplink: link_seed + 1)
autopilot: generic                       # generic (motor commands) | px4 | ardupilot (attitude-rate
                                         # setpoints, inner rate loop at 400 Hz)
params: []                               # initial personality parameters, "NAME=VALUE" each
