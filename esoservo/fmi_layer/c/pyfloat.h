/* Python's float semantics where the C library differs: `x ** n` (float_pow calls
 * the C pow on |x| and fixes the sign itself) and repr() for messages. */
#ifndef ESOSERVO_PYFLOAT_H
#define ESOSERVO_PYFLOAT_H
#include <math.h>
#include <stddef.h>

#if defined(__GNUC__) && !defined(_WIN32)
#define INTERNAL __attribute__((visibility("hidden")))
#else
#define INTERNAL
#endif

/* The C library's pow, called through a pointer the compiler cannot see through: compilers
 * turn pow(x, 2.0) into x*x, which is not always what the library (and so Python) gives. */
extern INTERNAL double (*volatile const py_libm_pow)(double, double);

/* x ** y as CPython computes it for floats (finite y) */
static inline double py_pow(double x, double y)
{
    if (y == 0.0) return 1.0;
    if (x < 0.0 && y == floor(y)) {
        double r = py_libm_pow(-x, y);
        return fmod(y, 2.0) != 0.0 ? -r : r;
    }
    return py_libm_pow(x, y);
}

/* repr(x) of a Python float: the shortest digits that read back as x */
INTERNAL void py_repr(double x, char *out, size_t size);

#endif
