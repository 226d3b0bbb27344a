# A 5 m square at 10 m altitude, starting and ending over the origin (MAVLink local NED:
# north, east; altitude up). Fly it from a hover at (0, 0, 10 m): `offboard mission upload
# config/missions/square.yaml --start`.
frame: local_ned
items:
  - waypoint: {north_m: 5, east_m: 0, altitude_m: 10, hold_s: 1, acceptance_radius_m: 0.3}
  - waypoint: {north_m: 5, east_m: 5, altitude_m: 10, hold_s: 1, acceptance_radius_m: 0.3}
  - waypoint: {north_m: 0, east_m: 5, altitude_m: 10, hold_s: 1, acceptance_radius_m: 0.3}
  - waypoint: {north_m: 0, east_m: 0, altitude_m: 10, hold_s: 1, acceptance_radius_m: 0.3}
