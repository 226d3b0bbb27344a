"""The daemon's own parameters (the MAVLink parameter protocol's table): pure.

:mod:`~offboard.core.params.table` names a documented subset of the config schema's keys as
MAVLink parameters; :mod:`~offboard.core.params.validate` checks a PARAM_SET against the
schema's own bounds and rules and lays stored values over a config.
"""
