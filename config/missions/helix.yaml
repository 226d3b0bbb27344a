# The paper's helix (section 5.1: R = 2 m, w = 0.2 rad/s, climb 0.2 m/s) as one MAV_CMD_USER_1
# item, from a hover at (0, 0, 10 m): the first point is 2 m north of the centre, i.e. the
# origin, so there is no transfer leg. Then hold the top, then land.
frame: local_ned
items:
  - helix: {centre_north_m: -2, centre_east_m: 0, altitude_m: 10, radius_m: 2,
            omega_rad_s: 0.2, climb_rate_m_s: 0.2, duration_s: 31.4}
  - waypoint: {north_m: 0, east_m: 0, altitude_m: 16.28, hold_s: 2}
