# SITL on this machine (README, "SITL"): the daemon flies offboard-sim on UDP loopback and
# keeps its files in the current directory instead of the systemd unit's /var paths. Run
# `offboard run --config config/sitl.yaml` from the clone's root. Every other key is the
# built-in default (offboard/config/default.yaml spells them all out).

link:
  vehicle_url: udpout:127.0.0.1:14560      # offboard-sim serve --listen udpin:127.0.0.1:14560
  gcs_url: udpin:127.0.0.1:14551           # `offboard mission`, `offboard status`, QGC

daemon:
  log_dir: ./logs                          # per-run CSV flight log

mission:
  storage_path: ./mission.json             # the accepted mission, kept across restarts
