# The on-board tilt filter: the two-state (angle, gyro bias) Kalman filter of TKJ Electronics'
# Arduino "Kalman" library, written out literally so a float32 host replica can repeat it op
# for op (tiltlog/kalman.py). Floats are 32-bit on the RP2040, 64-bit on CPython and in the
# wasm MicroPython build; the operations and their order are the same everywhere.


class Kalman:
    """Angle/bias Kalman filter (TKJ Electronics); update() is one predict + correct step.

    update(new_angle, new_rate, dt), in exactly this order (P is 2x2, starts at zeros):

        rate = new_rate - bias
        angle += dt * rate
        P00 += dt * (dt * P11 - P01 - P10 + Q_angle)
        P01 -= dt * P11
        P10 -= dt * P11
        P11 += Q_bias * dt
        S = P00 + R_measure
        K0 = P00 / S
        K1 = P10 / S
        y = new_angle - angle
        if y >= 180 or y < -180: y = (y + 180) % 360 - 180   (Python's floored %)
        angle += K0 * y
        if angle >= 180: angle -= 360
        elif angle < -180: angle += 360
        bias += K1 * y
        P00_old = P00; P01_old = P01
        P00 -= K0 * P00_old
        P01 -= K0 * P01_old
        P10 -= K1 * P00_old
        P11 -= K1 * P01_old

    The innovation y is wrapped into [-180, 180) so a measurement crossing +-180 deg is not a
    360 deg jump; the wrap is skipped when y is already in range, so the usual case carries no
    extra rounding. The angle state is folded back by one turn when it leaves [-180, 180),
    so it never grows on a rotation: in float32 a state of 100,000 deg resolves only 0.0078
    deg. The fold is exact (x - 360 has no rounding for 180 <= |x| <= 720, Sterbenz) and
    costs two comparisons when the angle is in range; a state more than a turn out (only
    from a step of more than a turn) comes back one turn per update. update() returns, and
    the board sends, this folded angle. reset(angle) starts the filter over: angle = the
    given (first accelerometer) angle, bias = 0, P = 0.

    P, K0 and K1 do not depend on the measurements: once P maps to itself at some dt, a step
    at that dt reuses them instead of computing them again (reset() has the details). The
    results are the same bits; on the board, where every float result is a heap object, it
    is 21 allocations a sample fewer. So set the parameters as attributes (q_angle, q_bias,
    r_measure: properties that forget the settled P) and only read P (p00, p01, p10, p11).
    """

    def __init__(self, q_angle=0.001, q_bias=0.003, r_measure=0.03):
        self._q_angle = q_angle
        self._q_bias = q_bias
        self._r_measure = r_measure
        self.reset(0.0)

    # The parameters are properties so that changing one also forgets the settled covariance
    # (below), which they determine: update() itself reads the plain attributes.
    @property
    def q_angle(self):
        return self._q_angle

    @q_angle.setter
    def q_angle(self, value):
        self._q_angle = value
        self._settled_dt = None

    @property
    def q_bias(self):
        return self._q_bias

    @q_bias.setter
    def q_bias(self, value):
        self._q_bias = value
        self._settled_dt = None

    @property
    def r_measure(self):
        return self._r_measure

    @r_measure.setter
    def r_measure(self, value):
        self._r_measure = value
        self._settled_dt = None

    def reset(self, angle):
        """Start over from this angle with zero bias and zero covariance."""
        self.angle = angle
        self.bias = 0.0
        self.rate = 0.0
        self.p00 = 0.0
        self.p01 = 0.0
        self.p10 = 0.0
        self.p11 = 0.0
        # The dt at which P has reached its fixed point, with that step's gains (None: it has
        # not). P, K0 and K1 depend only on P, dt and the parameters, never on the measurements,
        # and with dt held (a fixed sample rate) the float recursion lands on a P that maps to
        # itself bit for bit (float32: ~500 steps at 100 Hz, float64: ~1150). From then on a
        # step at that dt would compute the same P, K0 and K1 again: update() reuses them,
        # which skips 21 of the step's 29 float operations (each one a heap-allocated float on
        # the board) and changes no bit of any result.
        self._settled_dt = None
        self._k0 = 0.0
        self._k1 = 0.0

    def update(self, new_angle, new_rate, dt):
        """One step with the accelerometer angle (deg), gyro rate (deg/s) and dt (s)."""
        # Locals for speed (attribute access is the expensive part on both interpreters);
        # every line is one line of the docstring, in its order, except that dt * P11 is
        # computed once for its three uses (the same product: the same bits).
        bias = self.bias
        rate = new_rate - bias
        angle = self.angle + dt * rate
        if dt == self._settled_dt:
            k0 = self._k0  # P maps to itself at this dt: the same P, K0 and K1 again
            k1 = self._k1
        else:
            p00 = self.p00
            p01 = self.p01
            p10 = self.p10
            p11 = self.p11
            dt_p11 = dt * p11
            p00 = p00 + dt * (dt_p11 - p01 - p10 + self._q_angle)
            p01 = p01 - dt_p11
            p10 = p10 - dt_p11
            p11 = p11 + self._q_bias * dt
            s = p00 + self._r_measure
            k0 = p00 / s
            k1 = p10 / s
            n00 = p00 - k0 * p00
            n01 = p01 - k0 * p01
            n10 = p10 - k1 * p00
            n11 = p11 - k1 * p01
            # A fixed point, to the bit: equal and nonzero (0.0 == -0.0, and a signed zero
            # could round differently), and dt nonzero for the same reason.
            if (
                n00 == self.p00
                and n01 == self.p01
                and n10 == self.p10
                and n11 == self.p11
                and n00
                and n01
                and n10
                and n11
                and dt
            ):
                self._settled_dt = dt
                self._k0 = k0
                self._k1 = k1
            else:
                self._settled_dt = None  # P moved: a settled P of an earlier dt is gone
            self.p00 = n00
            self.p01 = n01
            self.p10 = n10
            self.p11 = n11
        y = new_angle - angle
        if y >= 180.0 or y < -180.0:
            y = (y + 180.0) % 360.0 - 180.0
        angle = angle + k0 * y
        if angle >= 180.0:
            angle = angle - 360.0
        elif angle < -180.0:
            angle = angle + 360.0
        self.bias = bias + k1 * y
        self.angle = angle
        self.rate = rate
        return angle
