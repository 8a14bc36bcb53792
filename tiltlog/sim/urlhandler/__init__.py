"""pyserial URL handlers of tiltlog (found through serial.protocol_handler_packages).

tiltlog.recording.ports.register_url_handlers() appends this package, after which
``serial.serial_for_url("sim://static")`` opens the simulated device (protocol_sim.py).
"""
