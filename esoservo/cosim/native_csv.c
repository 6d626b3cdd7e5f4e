/* CSV text of a block of recorded rows, as esoservo.cosim.result.CsvSink writes it:
   floats as Python's repr (the shortest text that reads back to the same double), the
   integer and boolean columns as integers, comma-separated, one line per row.

   The floats are formatted by Python's own PyOS_double_to_string (the function behind
   repr(float)), found in the running interpreter, so the text is repr's by construction.
   It allocates with PyMem_Malloc: called through ctypes.PyDLL, with the GIL held. */
#define _GNU_SOURCE         /* RTLD_DEFAULT */
#include <dlfcn.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

typedef char *(*to_string_fn)(double, char, int, int, int *);
typedef void (*free_fn)(void *);
#define ADD_DOT_0 0x02      /* Py_DTSF_ADD_DOT_0: "1.0", not "1" */

static to_string_fn to_string;
static free_fn mem_free;

__attribute__((visibility("default")))
int esoservo_csv_init(void) {
    to_string = (to_string_fn)dlsym(RTLD_DEFAULT, "PyOS_double_to_string");
    mem_free = (free_fn)dlsym(RTLD_DEFAULT, "PyMem_Free");
    return to_string != NULL && mem_free != NULL;
}

/* bytes written into out (capacity: at least rows * columns * 32), or -1 */
__attribute__((visibility("default")))
int64_t esoservo_csv_rows(const double *data, int64_t rows, int64_t columns,
                          const uint8_t *integer, char *out) {
    char *p = out;
    for (int64_t r = 0; r < rows; r++) {
        const double *row = data + r * columns;
        for (int64_t j = 0; j < columns; j++) {
            double x = row[j];
            if (j)
                *p++ = ',';
            if (integer[j]) {   /* int(x): exact below 2**63, else the double's integer */
                if (x > -9.2e18 && x < 9.2e18)
                    p += sprintf(p, "%lld", (long long)x);
                else
                    p += sprintf(p, "%.0f", x);
                continue;
            }
            char *text = to_string(x, 'r', 0, ADD_DOT_0, NULL);
            if (text == NULL)
                return -1;
            size_t n = strlen(text);
            memcpy(p, text, n);
            p += n;
            mem_free(text);
        }
        *p++ = '\n';
    }
    return p - out;
}
