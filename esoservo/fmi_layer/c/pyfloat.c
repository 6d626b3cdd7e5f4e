/* repr() of a Python float, for messages that must read as the Python builds' do. */
#include "pyfloat.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

INTERNAL double (*volatile const py_libm_pow)(double, double) = pow;

void py_repr(double x, char *out, size_t size)
{
    char digits[40], mantissa[40];
    int precision, exponent, n, i, pos;
    const char *sign = "";
    if (isnan(x)) { snprintf(out, size, "nan"); return; }
    if (isinf(x)) { snprintf(out, size, x > 0 ? "inf" : "-inf"); return; }
    if (signbit(x)) { sign = "-"; x = -x; }
    if (x == 0.0) { snprintf(out, size, "%s0.0", sign); return; }
    /* the fewest significant digits that round-trip */
    for (precision = 1; precision <= 17; precision++) {
        snprintf(digits, sizeof digits, "%.*e", precision - 1, x);
        if (strtod(digits, NULL) == x) break;
    }
    /* digits = d.ddde[+-]XX: split into the digit string and the exponent */
    n = 0;
    for (i = 0; digits[i] && digits[i] != 'e'; i++)
        if (digits[i] != '.') mantissa[n++] = digits[i];
    mantissa[n] = '\0';
    exponent = atoi(digits + i + 1);
    while (n > 1 && mantissa[n - 1] == '0') mantissa[--n] = '\0';
    if (exponent < -4 || exponent >= 16) {       /* CPython's 'r' format switches here */
        if (n > 1)
            snprintf(out, size, "%s%c.%se%c%02d", sign, mantissa[0], mantissa + 1,
                     exponent < 0 ? '-' : '+', abs(exponent));
        else
            snprintf(out, size, "%s%ce%c%02d", sign, mantissa[0], exponent < 0 ? '-' : '+',
                     abs(exponent));
        return;
    }
    pos = 0;
    pos += snprintf(out + pos, size - pos, "%s", sign);
    if (exponent < 0) {
        pos += snprintf(out + pos, size - pos, "0.");
        for (i = 0; i < -exponent - 1; i++) pos += snprintf(out + pos, size - pos, "0");
        snprintf(out + pos, size - pos, "%s", mantissa);
    } else if (n <= exponent + 1) {
        pos += snprintf(out + pos, size - pos, "%s", mantissa);
        for (i = n; i < exponent + 1; i++) pos += snprintf(out + pos, size - pos, "0");
        snprintf(out + pos, size - pos, ".0");
    } else {
        pos += snprintf(out + pos, size - pos, "%.*s.%s", exponent + 1, mantissa,
                        mantissa + exponent + 1);
    }
}
