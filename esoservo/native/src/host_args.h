/* What a host passes at instantiation, checked the same way by every C layer of our FMUs
 * (native builds: fmi2.c / fmi3.c; Python builds: fmu_support/native_wrapper*.c): an
 * instance name is data from code we do not control. The lines are rules.py's
 * (ESO_FMT_NAME_*, generated into eso_tables.h); every line reaches the host as
 * ("%s", line), never as a format. Needs eso_tables.h first. */
#ifndef ESOSERVO_HOST_ARGS_H
#define ESOSERVO_HOST_ARGS_H
#include <math.h>
#include <string.h>

/* 1 if s is well-formed UTF-8 (no overlong 2-byte forms, nothing above U+10FFFF) */
static inline int host_utf8_ok(const char *text)
{
    const unsigned char *s = (const unsigned char *)text;
    while (*s) {
        int extra, i;
        if (*s < 0x80) { s++; continue; }
        else if ((*s & 0xE0) == 0xC0 && *s >= 0xC2) extra = 1;
        else if ((*s & 0xF0) == 0xE0) extra = 2;
        else if ((*s & 0xF8) == 0xF0 && *s <= 0xF4) extra = 3;
        else return 0;
        s++;
        for (i = 0; i < extra; i++, s++)
            if ((*s & 0xC0) != 0x80) return 0;
    }
    return 1;
}

/* the name the host's logger is given for instance `name` (NULL or not UTF-8: "?") */
static inline const char *host_shown_name(const char *name)
{
    return name && host_utf8_ok(name) ? name : ESO_NAME_SHOWN_WHEN_UNUSABLE;
}

/* NULL if `name` is a usable instance name, else the printf format (one %s: the function) */
static inline const char *host_name_problem(const char *name)
{
    if (!name || !name[strspn(name, " \t\r\n")]) return ESO_FMT_NAME_EMPTY;
    if (!host_utf8_ok(name)) return ESO_FMT_NAME_NOT_UTF8;
    return NULL;
}

/* 1 if the experiment's times are refused (rules.EXPERIMENT_REFUSED): a start time that is
 * not finite, or a defined stop time that is not finite or is before the start */
static inline int host_experiment_refused(double start, int stop_defined, double stop)
{
    return !(isfinite(start) && (!stop_defined || (isfinite(stop) && stop >= start)));
}

/* what the state lines call an FMU state pointer the host passes */
#define HOST_STATE_GETTER (ESO_FMI_VERSION == 2 ? "fmi2GetFMUstate" : "fmi3GetFMUState")
#define HOST_STATE_DESERIALIZER (ESO_FMI_VERSION == 2 ? "fmi2DeSerializeFMUstate" : "fmi3DeserializeFMUState")

/* The FMI 2 status queries, answered alike by every build (rules.STATUS_KINDS): kind is
 * fmi2StatusKind (0 DoStepStatus, 2 LastSuccessfulTime, 3 Terminated), query the function
 * (0 fmi2GetStatus, 1 Real, 2 Integer, 3 Boolean, 4 String), last_step the status of the last
 * doStep (0 if none), t_end where the last successful step ended [s]. Writes the answer and
 * returns 1, or returns 0: the kind is not provided for that function (Discard + line). */
enum { HOST_GET_STATUS, HOST_GET_REAL_STATUS, HOST_GET_INTEGER_STATUS, HOST_GET_BOOLEAN_STATUS,
       HOST_GET_STRING_STATUS };
static inline int host_status_answer(int query, int kind, int last_step, double t_end, void *value)
{
    if (query == HOST_GET_STATUS && kind == 0) { *(int *)value = last_step; return 1; }
    if (query == HOST_GET_REAL_STATUS && kind == 2) { *(double *)value = t_end; return 1; }
    if (query == HOST_GET_BOOLEAN_STATUS && kind == 3) { *(int *)value = last_step == 2; return 1; }
    return 0;
}

#endif
