"""The vehicle stand-in: an RK4 plant of the quadrotor and a MAVLink emulator around it."""
