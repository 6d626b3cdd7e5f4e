/* CSV text of a block of recorded rows, as esoservo.cosim.result.CsvSink writes it:
   floats as Python's repr, the integer and boolean columns as integers, comma-separated,
   one line per row.

   repr(x) is the shortest decimal that reads back to x (round to nearest, ties to even:
   the interval's ends belong to it when x's significand is even), the closest to x among
   those, ties to an even last digit; printed in exponent form when the decimal point
   falls before the fourth leading zero or after the 16th digit. The digits are found by
   Schubfach (R. Giulietti, "The Schubfach way to render doubles", 2020): with
   k = floor(log10(2^q)) the rounding interval of x = c 2^q holds at most one multiple of
   10^(k+1) and at least one of 10^k; the products by 10^-k are rounded to odd, which
   keeps every comparison with an integer exact. G, K_MIN, K_MAX and the FLOOR_LOG
   macros come from esoservo/cosim/native_csv_table.py, prepended at compile time.

   No allocation, no Python: called through ctypes.CDLL, the GIL released. */
#include <stdint.h>
#include <string.h>

typedef unsigned __int128 u128;

#define C_MIN ((uint64_t)1 << 52)
#define Q_MIN (-1074)

/* g x / 2^127 rounded to odd, g = G[.][0] 2^63 + G[.][1], x < 2^61: the floor, its
   lowest bit set when the fraction is nonzero in its first 63 bits. g exceeds 10^-k 2^r
   by at most one: what lies below those 63 bits comes from that excess (the paper's
   proof), so a product that is exact with 10^-k (a tie) is seen as exact. Computing the
   whole fraction instead breaks the ties (tests/test_result_writers.py). */
static inline uint64_t round_to_odd(const uint64_t *g, uint64_t x) {
    u128 upper = (u128)g[0] * x;                            /* y1 2^64 + y0 */
    uint64_t x1 = (uint64_t)(((u128)g[1] * x) >> 64);
    uint64_t z = ((uint64_t)upper >> 1) + x1;               /* < 2^64 */
    uint64_t floor = (uint64_t)(upper >> 64) + (z >> 63);
    const uint64_t low63 = ((uint64_t)1 << 63) - 1;
    return floor | (((z & low63) + low63) >> 63);
}

/* x = c 2^q > 0 (c < 2^53) as f 10^e, f the shortest, closest digits */
static void shortest(uint64_t c, int q, uint64_t *f_out, int *e_out) {
    uint64_t out = c & 1;                   /* odd: the interval's ends are excluded */
    uint64_t cb = c << 2, cbr = cb + 2, cbl;
    int k;
    if (c != C_MIN || q == Q_MIN) {
        cbl = cb - 2;
        k = FLOOR_LOG10_POW2(q);
    } else {                                /* a power of two: the gap below is half */
        cbl = cb - 1;
        k = FLOOR_LOG10_THREE_QUARTERS_POW2(q);
    }
    int h = q + FLOOR_LOG2_POW10(-k) + 2;   /* 2 .. 5: 4 x 10^-k = cb g 2^(h - 127) */
    const uint64_t *g = G[k - K_MIN];
    uint64_t vb = round_to_odd(g, cb << h);     /* 4 x 10^-k, rounded to odd */
    uint64_t vbl = round_to_odd(g, cbl << h);   /* the interval's ends, the same */
    uint64_t vbr = round_to_odd(g, cbr << h);
    uint64_t s = vb >> 2;                       /* floor(x 10^-k) */
    uint64_t sp10 = s / 10 * 10, tp10 = sp10 + 10;
    int upin = vbl + out <= sp10 << 2;          /* sp10 10^k in the interval */
    int wpin = (tp10 << 2) + out <= vbr;
    uint64_t f;
    if (upin != wpin) {                         /* the one multiple of 10^(k+1) */
        f = upin ? sp10 : tp10;
    } else {
        uint64_t t = s + 1;
        int uin = vbl + out <= s << 2;
        int win = (t << 2) + out <= vbr;
        if (uin != win) {
            f = uin ? s : t;
        } else {                                /* both: the closer, ties to even */
            int64_t cmp = (int64_t)(vb - ((s + t) << 1));
            f = cmp < 0 || (cmp == 0 && (s & 1) == 0) ? s : t;
        }
    }
    int e = k;
    while (f % 10 == 0) {
        f /= 10;
        e++;
    }
    *f_out = f;
    *e_out = e;
}

static const char PAIRS[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

/* the 8 decimal digits of v < 10^8, leading zeros included */
static inline void eight_digits(uint32_t v, char *p) {
    uint32_t hi = v / 10000, lo = v % 10000;
    memcpy(p, PAIRS + 2 * (hi / 100), 2);
    memcpy(p + 2, PAIRS + 2 * (hi % 100), 2);
    memcpy(p + 4, PAIRS + 2 * (lo / 100), 2);
    memcpy(p + 6, PAIRS + 2 * (lo % 100), 2);
}

/* the decimal digits of v, no leading zeros; returns their count (1 .. 20) */
static inline int digits(uint64_t v, char *p) {
    char tmp[24];
    char *end = tmp + sizeof tmp, *d = end;
    while (v >= 100000000) {            /* 8 digits at a time, in 32-bit arithmetic */
        d -= 8;
        eight_digits((uint32_t)(v % 100000000), d);
        v /= 100000000;
    }
    uint32_t w = (uint32_t)v;
    while (w >= 100) {
        d -= 2;
        memcpy(d, PAIRS + 2 * (w % 100), 2);
        w /= 100;
    }
    if (w >= 10) {
        d -= 2;
        memcpy(d, PAIRS + 2 * w, 2);
    } else {
        *--d = (char)('0' + w);
    }
    int n = (int)(end - d);
    memcpy(p, d, (size_t)n);
    return n;
}

/* repr(x) into p; returns its length (at most 24) */
static inline int repr_text(double x, char *p) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    uint64_t t = bits & (C_MIN - 1);
    int be = (int)(bits >> 52 & 0x7ff);
    char *start = p;
    if (be == 0x7ff) {                  /* as PyOS_double_to_string: NaN has no sign */
        if (t)
            return memcpy(p, "nan", 3), 3;
        if (bits >> 63)
            *p++ = '-';
        memcpy(p, "inf", 3);
        return (int)(p + 3 - start);
    }
    if (bits >> 63)
        *p++ = '-';
    if (be == 0 && t == 0) {
        memcpy(p, "0.0", 3);
        return (int)(p + 3 - start);
    }
    uint64_t c = be ? t | C_MIN : t, f;
    int q = be ? be - 1075 : Q_MIN, e;
    shortest(c, q, &f, &e);
    char d[24];
    int n = digits(f, d);
    int point = n + e;                  /* x = 0.d1d2... 10^point */
    if (point <= -4 || point > 16) {    /* d1.d2...e+XX, two exponent digits at least */
        *p++ = d[0];
        if (n > 1) {
            *p++ = '.';
            memcpy(p, d + 1, (size_t)(n - 1));
            p += n - 1;
        }
        int x10 = point - 1;
        *p++ = 'e';
        *p++ = x10 < 0 ? '-' : '+';
        unsigned a = (unsigned)(x10 < 0 ? -x10 : x10);
        if (a >= 100) {
            *p++ = (char)('0' + a / 100);
            a %= 100;
        }
        memcpy(p, PAIRS + 2 * a, 2);
        p += 2;
    } else if (point <= 0) {            /* 0.000ddd */
        memcpy(p, "0.", 2);
        p += 2;
        memset(p, '0', (size_t)-point);
        p += -point;
        memcpy(p, d, (size_t)n);
        p += n;
    } else if (point >= n) {            /* ddd000.0 */
        memcpy(p, d, (size_t)n);
        p += n;
        memset(p, '0', (size_t)(point - n));
        p += point - n;
        memcpy(p, ".0", 2);
        p += 2;
    } else {                            /* dd.ddd */
        memcpy(p, d, (size_t)point);
        p += point;
        *p++ = '.';
        memcpy(p, d + point, (size_t)(n - point));
        p += n - point;
    }
    return (int)(p - start);
}

__attribute__((visibility("default")))
int esoservo_repr(double x, char *p) {
    return repr_text(x, p);
}

/* int(x) of an integer or boolean column: an integer-valued double, |x| < 2^64
   (result.CsvSink formats any other block in Python) */
static int integer_text(double x, char *p) {
    if (x < 0) {
        *p = '-';
        return 1 + digits((uint64_t)-x, p + 1);
    }
    return digits((uint64_t)x, p);
}

/* bytes written into out (capacity: at least rows * (columns * 25 + 1)) */
__attribute__((visibility("default")))
int64_t esoservo_csv_rows(const double *data, int64_t rows, int64_t columns,
                          const uint8_t *integer, char *out) {
    char *p = out;
    for (int64_t r = 0; r < rows; r++) {
        const double *row = data + r * columns;
        for (int64_t j = 0; j < columns; j++) {
            if (j)
                *p++ = ',';
            p += integer[j] ? integer_text(row[j], p) : repr_text(row[j], p);
        }
        *p++ = '\n';
    }
    return p - out;
}
