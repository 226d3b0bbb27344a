"""``offboard mission``: the ground side of missions.

* ``files``   mission files (our YAML, QGC WPL 110) -> raw items, and back.
* ``client``  the mission protocol from the GCS side over UDP (upload, download, clear, watch).
* ``cli``     the ``offboard mission ...`` subcommands.

The mission logic itself (items, validation, transfer state machine, trajectory, executor)
is pure and lives in ``offboard.core.mission``.
"""
