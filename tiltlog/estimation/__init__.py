"""Angle estimation beside the Kalman filter (tiltlog.kalman): baseline filters, the sweep grids
of filter configurations, and degree helpers. Pure functions over arrays."""
