"""Single-layer MPC offboard controller for a quadrotor (Alexis-style fictitious constraints).

The core (``model``, ``control``, ``reference``, ``frames``, ``safety``) is pure: it takes
numbers and time as arguments. Only the shells (``link``, ``daemon``, ``cli``) touch sockets
and clocks.
"""

__version__ = "0.1.0"
