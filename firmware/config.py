# The one place for the board's settings: pins, bus, sensor ranges, filter and loop defaults.
#
# main.boot() builds the hardware from the pin constants; Firmware(config=...) takes a dict of
# overrides of SETTINGS (unknown names are refused, so a typo can't silently do nothing).
# Edit this file on the board to change the defaults; the host can change the rate and the
# filter at run time (CMD_SET_RATE, CMD_SET_FILTER).

# ---- wiring (see firmware/README.md) ----
I2C_ID = 0  # I2C0: GP4/GP5 are one of its pin pairs
SDA_PIN = 4
SCL_PIN = 5
I2C_FREQ = 400000  # fast mode; the MPU6050 supports 400 kHz
LED_PIN = 18  # the study's "recording" LED: lit while streaming; None for no LED

# 0.2.0: the on-board filter folds its angle state into [-180, 180) (a long rotation kept its
# float32 resolution); replay reproduces 0.1.x boards only up to their first ±180° crossing.
FW_VERSION = (0, 2, 0)

SETTINGS = {
    "i2c_addr": 0x68,  # 0x69 when the breakout's AD0 pin is tied high
    "sample_rate_hz": 100,  # the study's rate; CMD_SET_RATE takes 1..1000
    "accel_range_g": 2,  # 2, 4, 8 or 16
    "gyro_range_dps": 250,  # 250, 500, 1000 or 2000
    "dlpf_cfg": 3,  # CONFIG.DLPF_CFG: 3 = 44 Hz accel / 42 Hz gyro bandwidth, 1 kHz output
    "smplrt_div": 0,  # sensor output rate = 1 kHz / (1 + div) with the DLPF on; we poll it
    # Tilt about the x axis: angle_acc = atan2(a_y, a_z) and the x gyro measures its rate.
    # (Integrating another axis is the study's "gyro could not recognise the rotation".)
    "acc_num_axis": 1,
    "acc_den_axis": 2,
    "gyro_axis": 0,
    "gyro_sign": 1,
    # The on-board Kalman filter (TKJ Electronics' defaults).
    "q_angle": 0.001,
    "q_bias": 0.003,
    "r_measure": 0.03,
    # Gyro bias calibration at start-up: this many reads, this far apart, board held still.
    "calib_samples": 200,
    "calib_interval_us": 1000,
    "settle_ms": 100,  # after waking the sensor: PLL lock and gyro start-up (datasheet: 30 ms)
    # Loop.
    "autostart": False,  # True: stream from power-up without waiting for CMD_START
    "spin_us": 100,  # run() sleeps until this close to a deadline, then spins (0: sleep only)
    "idle_poll_us": 1000,  # how often an idle loop looks at the input
    "status_interval_us": 1000000,  # STATUS once a second while streaming
    "log_interval_us": 1000000,  # at most one I2C-error LOG frame per interval
    "ticks_period": 1 << 30,  # period of time.ticks_us() (RP2040), reported in HELLO
}


def settings(overrides=None):
    """SETTINGS with the given overrides applied; an unknown name is a ValueError."""
    merged = dict(SETTINGS)
    if overrides:
        for name in overrides:
            if name not in SETTINGS:
                raise ValueError("unknown firmware setting: %s" % name)
            merged[name] = overrides[name]
    return merged
