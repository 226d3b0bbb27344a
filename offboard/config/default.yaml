# The paper's vehicle (Fig. 1) and loop (sections 4-5), with the MPC tuned as the flight
# profile. Every key is optional: a missing key takes the built-in default, which is the value
# written here. `profile: paper` instead starts from the paper's own MPC values (N = 70,
# rho = 0.01, no delay or rotor-lag compensation); the file's keys override either. Unknown
# keys are refused, and every number has a physical range (see offboard/config/schema.py).
# The emulator's settings are not here: offboard-sim reads its own file (sim/emulator.yaml).

profile: flight                            # flight | paper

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
  prediction_horizon: 90                   # N
  control_horizon: 5                       # M
  output_weights: [25, 25, 3000, 0, 0, 10]  # mu for [x, y, z, roll, pitch, yaw]
  rate_weights: [0.0, 0.0]                 # mu on roll and pitch rates (outputs when > 0)
  input_weights: [1000, 1000, 1000, 1000]  # rho
  output_constraints:                      # the "fictitious" bands (deg for angles, m for x/y/z)
    - {output: roll, min: -5.0, max: 5.0}
    - {output: pitch, min: -5.0, max: 5.0}
  prediction_model: derived                # derived (linearised here) | paper (eq. 4 as printed)
  hover_altitude_m: 10.0
  slack_weight: 10000.0                    # relaxed QP: quadratic weight on the slack
  slack_linear_weight: 1000.0              # relaxed QP: linear (exact-penalty) weight
  max_shifted_ticks: 4                     # ticks of the last plan before the LQR fallback
  actuator_delay_s: 0.01                   # command sent -> rotors act (link, autopilot, ESC), s
  motor_time_constant_s: 0.01              # rotor lag tau, s; > 0: rotor speeds as MPC states
  schedule_input_matrix: false             # B re-linearised at the rotor speeds (12-state only)
  move_steps: [0, 2, 4, 8, 16]             # prediction step of each move (blocking); []: 0..M-1
  translation_increment_gain: 0.4          # measured share of the x/y/z increment (1: measured)

solver:
  backend: daqp                            # daqp (persistent fast path) | any qpsolvers name
  primal_tolerance: 1.0e-6
  iteration_limit: 1000
  deadline_s: 0.025

controller: mpc                            # mpc | pid | backstepping

pid:                                       # controller: pid (Castillo et al. 2004); holds z and attitude only
  altitude_gains: [2.25, 0.3, 3.0]         # (kp, ki, kd) per unit mass on z
  roll_pitch_gains: [100.0, 20.0, 14.0]    # (kp, ki, kd) per unit inertia on roll and pitch
  yaw_gains: [4.0, 0.5, 4.0]
  integral_limit: 6.0
  integral_zone_m: 1.0                     # integrators run only this close to the setpoint
  integral_zone_deg: 2.0
  max_vertical_accel_m_s2: 9.0             # the altitude PID's acceleration demand is clipped

backstepping:                              # controller: backstepping (Bouabdallah and Siegwart 2005)
  roll_alphas: [10.0, 10.0]
  pitch_alphas: [10.0, 10.0]
  yaw_alphas: [2.0, 2.0]
  z_alphas: [1.5, 1.5]
  x_alphas: [0.7, 3.0]
  y_alphas: [0.7, 3.0]
  max_tilt_deg: 35.0                       # virtual roll/pitch commands clipped (not in the paper)
  max_vertical_accel_m_s2: 12.0
  max_feedforward_speed_m_s: 3.0           # reference derivatives from the preview are clipped
  max_feedforward_accel_m_s2: 3.0

link:                                      # the daemon's MAVLink endpoints (offboard run)
  vehicle_url: udpout:127.0.0.1:14560      # the vehicle / emulator; the daemon talks first
  gcs_url: udpin:127.0.0.1:14551           # ground stations and `offboard mission`; none: off
  system_id: 1                             # same system as the vehicle
  component_id: 191                        # MAV_COMP_ID_ONBOARD_COMPUTER
  vehicle_system_id: 1
  vehicle_component_id: 1
  heartbeat_timeout_s: 5.0                 # vehicle lost after this long without HEARTBEAT (5 beats)
  motor_command_autopilots: [0]            # MAV_AUTOPILOT of vehicles that take per-motor commands
  gcs_targets: ["127.0.0.1:14550"]         # GCSs always sent to (QGC autoconnect); []: none
  gcs_broadcast: null                      # e.g. 192.168.1.255:14550 (SO_BROADCAST); null: off
  uid: 0                                   # AUTOPILOT_VERSION.uid; 0: from /etc/machine-id
  gcs_signing: null                        # MAVLink 2 signing on the GCS link; null: off. E.g.:
  #   key_file: /etc/offboard/gcs.key      #   64 hex chars (offboard signing keygen), mode 0600
  #   allow_unsigned: [RADIO_STATUS]       #   accepted unsigned (RADIO_STATUS, RADIO, ADSB_VEHICLE)
  #   timestamp_file: null                 #   null: signing-gcs.json beside mission.storage_path
  #   link_id: 0                           #   the link id we sign with (0..255)
  vehicle_signing: null                    # the same on the vehicle link (signing-vehicle.json)
  gcs_allowed_sysids: [255, 245]           # who may command: QGC / MAVProxy / offboard mission, MAVSDK
  gcs_anyone_may_command: false            # true: any sysid may command (closed bench networks only)
  vehicle_bind: auto                       # udpout: HOST[:PORT] to bind; auto: the route's address (127.0.0.1 on loopback)
  vehicle_peer: null                       # udpin: the one HOST:PORT taken (e.g. PX4 SITL 127.0.0.1:14580); null: anyone

daemon:
  clock: realtime                          # realtime (monotonic 20 Hz) | lockstep (per state)
  output_mode: auto                        # auto (the autopilot's) | actuator (0..1 of max speed) | motor_speed (rad/s) | attitude_rate (PX4, ArduPilot)
  motor_channels: [0, 1, 2, 3]             # controls[] index of motors 1 front .. 4 left
  arm_on_start: false                      # SITL convenience only: arm once the link is up
  log_dir: /var/log/offboard               # per-run CSV flight log (and tlog)
  stream_rate_hz: 50.0                     # ATTITUDE / LOCAL_POSITION_NED rate requested
  telemetry_decimation: 1                  # solver DEBUG_VECT every this many ticks
  tlog: false                              # also record the vehicle link traffic
  log_max_mb: 1024.0                       # the runs' logs in log_dir take at most this (oldest deleted first)
  log_keep: 100                            # at most this many runs' logs kept in log_dir
  busy_poll_s: 0.0                         # poll the links this long before sleeping (0.05: never sleep; costs a core)

autopilot:                                 # PX4 / ArduPilot (attitude_rate output)
  hover_throttle: null                     # fallback if the vehicle gives no MPC_THR_HOVER / MOT_THST_HOVER; null: read it

safety:                                    # rung 5: stop commanding, vehicle failsafe takes over
  stale_state_periods: 3.0                 # no complete state for this many periods
  max_tilt_deg: 45.0
  min_altitude_m: -1.0                     # model frame z (up)
  max_altitude_m: 120.0
  geofence_radius_m: 200.0                 # horizontal, from the origin
  max_fallback_ticks: 40                   # consecutive LQR-fallback ticks (latched)
  max_consecutive_overruns: 10             # consecutive missed control periods (latched)
  divergence_enabled: false                # MPC watchdog: measured vs one-step-predicted outputs
  divergence_position_m: 0.5               # filtered |x, y, z innovation| that drops to the LQR
  divergence_attitude_deg: 3.0             # filtered |roll, pitch, yaw innovation| that drops to the LQR
  divergence_filter_ticks: 4.0             # moving-average time constant, control periods
  divergence_hold_ticks: 10                # LQR at least this long after a trip
  divergence_max_trips: 3                  # hand over at this many trips (latched)

session:                                   # the vehicle session: arming, takeoff, landing, stop
  arm_stream_s: 0.6                        # idle commands stream this long before an arm
  arm_timeout_s: 3.0                       # an unanswered arm / disarm fails after
  arm_max_tilt_deg: 10.0                   # arming refused beyond this roll / pitch
  takeoff_altitude_m: 10.0                 # above the ground, when a takeoff names none
  climb_speed_m_s: 1.5                     # takeoff ramp
  climb_accel_m_s2: 1.0
  descent_speed_m_s: 1.0                   # landing ramp, down to land_slow_height_m
  land_speed_m_s: 0.5                      # below land_slow_height_m
  land_slow_height_m: 2.0
  descent_accel_m_s2: 1.0
  touchdown_height_m: 0.3                  # touchdown: below this height ...
  touchdown_speed_m_s: 0.3                 # ... and this vertical speed ...
  touchdown_time_s: 0.5                    # ... for this long, thrust below the fraction of hover
  touchdown_thrust_fraction: 0.9
  disarm_landed_s: 2.0                     # PX4's COM_DISARM_LAND
  disarm_preflight_s: 10.0                 # armed on the ground without a takeoff (COM_DISARM_PRFLT)
  crash_speed_m_s: 2.0                     # touchdown faster than this: crash (latched)
  crash_tilt_deg: 60.0                     # tilt beyond this ...
  crash_height_m: 1.0                      # ... below this height: crash (latched)
  stop_action: land                        # on SIGTERM / SIGINT in flight: land | hold | handover
  stop_ack_timeout_s: 1.0
  restart_in_air: hold                     # vehicle armed in the air at start: hold | leave
  ground_altitude_m: 0.0                   # model-frame z of the ground unless armed on it

reference:                                 # flown until a mission is started
  kind: hold                               # hold | steps | helix
  position_m: [0.0, 0.0, 10.0]             # hold point / start of the steps or the helix
  yaw_deg: 0.0
  steps: []                                # e.g. [{at_s: 1.0, output: x, value: 10.0}]
  helix_radius_m: 2.0                      # the paper's helix (section 5.1)
  helix_omega_rad_s: 0.2
  helix_climb_rate_m_s: 0.2
  helix_start_s: 0.0
  helix_duration_s: null                   # null: forever

mission:                                   # the mission microservice (offboard mission ...)
  max_items: 256
  storage_path: /var/lib/offboard/mission.json   # StateDirectory of the systemd unit
  item_timeout_s: 1.5                      # per-item wait before a retry (mission protocol)
  max_retries: 5
  cruise_speed_m_s: 2.0
  max_speed_m_s: 5.0
  climb_speed_m_s: 1.0
  descent_speed_m_s: 0.7
  max_vertical_speed_m_s: 2.0
  horizontal_accel_m_s2: 0.5               # peak acceleration of a leg (the 5 deg band: 0.86)
  vertical_accel_m_s2: 0.5
  yaw_rate_deg_s: 30.0
  acceptance_radius_m: 0.5                 # for items that give 0
  land_descent_speed_m_s: 0.5
  current_interval_s: 1.0                  # MISSION_CURRENT period
  home_latitude_deg: null                  # set both to accept MAV_FRAME_GLOBAL* items
  home_longitude_deg: null
  home_altitude_m: 0.0
  resume_on_restart: false                 # after a restart in the air: resume the interrupted mission
