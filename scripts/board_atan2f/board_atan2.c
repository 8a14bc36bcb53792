/* MicroPython's degrees(atan2(num, den)) as the rp2 port computes it: lib/libm's atan2f and
 * atanf (atan2f.c, atanf.c, libm.h here: MicroPython 1c3c201, renamed mp_* so they do not
 * clash with the C library's), the int16 counts converted to float, and one float multiply by
 * 180/pi folded in float (py/modmath.c, MICROPY_FLOAT_CONST(180.0) / MP_PI). */
#include <stdint.h>
float mp_atan2f(float y, float x);
#define MP_PI 3.14159265358979323846F
static const float DEG = 180.0F / MP_PI;

/* out[j] = the board's angle for counts (num, den_lo + j), j < count */
void board_row(int num, int den_lo, int count, float *out) {
    for (int j = 0; j < count; j++) out[j] = mp_atan2f((float)num, (float)(den_lo + j)) * DEG;
}

/* out[i] = the board's angle for counts (num[i], den[i]), i < n */
void board_acc_deg(const int16_t *num, const int16_t *den, float *out, int n) {
    for (int i = 0; i < n; i++) out[i] = mp_atan2f((float)num[i], (float)den[i]) * DEG;
}
