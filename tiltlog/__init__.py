"""tiltlog: lossless recording and replay of MPU6050 tilt experiments."""

__version__ = "0.1.0"
