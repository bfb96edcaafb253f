"""ionet: real-time inertial odometry (IONet) over a pure-numpy core."""

__version__ = "0.1.0"
