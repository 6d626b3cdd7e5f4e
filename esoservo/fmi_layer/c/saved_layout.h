/* The serialized FMU state, layout version 1: the C half of fmi_layer/saved_state.py
 * (which documents the layout and is its home). Read with explicit little-endian byte
 * access, never by casting the host's buffer. Used by the native core (whole state) and
 * by the Python builds' C layer (the header, before anything is forwarded). Needs
 * fmi_rules.h first (FMI_RULE_N_STATES ...). */
#ifndef ESOSERVO_SAVED_LAYOUT_H
#define ESOSERVO_SAVED_LAYOUT_H
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define SAVED_MAGIC "ESOSTATE"
#define SAVED_LAYOUT_VERSION 1u
#define SAVED_HEADER_SIZE 84u
#define SAVED_CRC_FROM 20u
#define SAVED_FLAG_T_END 1u
#define SAVED_FLAG_MODEL 2u
#define SAVED_MT_WORDS 624
#define SAVED_REFUSED_PREFIX "ESOSTATE-REFUSED:"   /* saved_state.REFUSED_PREFIX */
enum { SAVED_F64 = 0, SAVED_MT19937 = 1 };   /* the kinds of a model field */

static inline void saved_put_u32(unsigned char *p, uint32_t x)
{
    p[0] = (unsigned char)x; p[1] = (unsigned char)(x >> 8); p[2] = (unsigned char)(x >> 16);
    p[3] = (unsigned char)(x >> 24);
}

static inline uint32_t saved_get_u32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static inline void saved_put_f64(unsigned char *p, double x)
{
    uint64_t bits;
    int k;
    memcpy(&bits, &x, sizeof bits);
    for (k = 0; k < 8; k++) p[k] = (unsigned char)(bits >> (8 * k));
}

static inline double saved_get_f64(const unsigned char *p)
{
    uint64_t bits = 0;
    double x;
    int k;
    for (k = 0; k < 8; k++) bits |= (uint64_t)p[k] << (8 * k);
    memcpy(&x, &bits, sizeof x);
    return x;
}

/* zlib's CRC-32 (reflected, polynomial 0xEDB88320) */
static inline uint32_t saved_crc32(const unsigned char *p, size_t n)
{
    uint32_t crc = 0xFFFFFFFFu;
    size_t i;
    int k;
    for (i = 0; i < n; i++) {
        crc ^= p[i];
        for (k = 0; k < 8; k++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return crc ^ 0xFFFFFFFFu;
}

typedef struct {
    uint32_t length, schema, fmi_version, flags;
    int32_t state;
    double start_time, t_end;
} SavedStateHeader;

/* The header of `bytes` checked: 1, or 0 with the one-line reason in why. expected_length
 * and schema 0: not known to the caller (the Python side checks them). */
static inline int saved_check_header(const unsigned char *bytes, size_t n, size_t expected_length,
                                     uint32_t schema, const char *model_name, uint32_t fmi_version,
                                     SavedStateHeader *h, char *why, size_t why_size)
{
    char name[33];
    if (bytes == NULL) { snprintf(why, why_size, "the buffer is NULL"); return 0; }
    if (n < SAVED_HEADER_SIZE) {
        snprintf(why, why_size, "%zu bytes, fewer than the %u of the header", n, SAVED_HEADER_SIZE);
        return 0;
    }
    if (memcmp(bytes, SAVED_MAGIC, 8) != 0) {
        snprintf(why, why_size, "no ESOSTATE magic: not a serialized FMU state of our FMUs");
        return 0;
    }
    if (saved_get_u32(bytes + 8) != SAVED_LAYOUT_VERSION) {
        snprintf(why, why_size, "layout version %u; this build reads version %u", (unsigned)saved_get_u32(bytes + 8),
                 SAVED_LAYOUT_VERSION);
        return 0;
    }
    h->length = saved_get_u32(bytes + 12);
    if (h->length != n) {
        snprintf(why, why_size, "%zu bytes, but its header says %u", n, (unsigned)h->length);
        return 0;
    }
    if (expected_length && n != expected_length) {
        snprintf(why, why_size, "%zu bytes; a state of this FMU has %zu", n, expected_length);
        return 0;
    }
    if (saved_crc32(bytes + SAVED_CRC_FROM, n - SAVED_CRC_FROM) != saved_get_u32(bytes + 16)) {
        snprintf(why, why_size, "the checksum does not match: the bytes were changed");
        return 0;
    }
    memcpy(name, bytes + 20, 32);
    name[32] = '\0';
    if (strcmp(name, model_name) != 0 || strlen(model_name) > 32) {
        snprintf(why, why_size, "a state of another model, not of %s", model_name);
        return 0;
    }
    h->schema = saved_get_u32(bytes + 52);
    h->fmi_version = saved_get_u32(bytes + 56);
    if (h->fmi_version != fmi_version) {
        snprintf(why, why_size, "a state of an FMI %u build; this one is FMI %u", (unsigned)h->fmi_version,
                 (unsigned)fmi_version);
        return 0;
    }
    if (schema && h->schema != schema) {
        snprintf(why, why_size, "a state of another version of %s (schema %08x; this one: %08x)", model_name,
                 (unsigned)h->schema, (unsigned)schema);
        return 0;
    }
    h->state = (int32_t)saved_get_u32(bytes + 60);
    h->flags = saved_get_u32(bytes + 64);
    h->start_time = saved_get_f64(bytes + 68);
    h->t_end = saved_get_f64(bytes + 76);
    if (h->state < 0 || h->state > FMI_RULE_ERROR) {
        snprintf(why, why_size, "state index %d is not one of instantiated, initialization, step, terminated, "
                 "error", (int)h->state);
        return 0;
    }
    if (h->flags & ~(SAVED_FLAG_T_END | SAVED_FLAG_MODEL)) {
        snprintf(why, why_size, "flags %#x has bits this layout does not define", (unsigned)h->flags);
        return 0;
    }
    if ((h->flags & SAVED_FLAG_MODEL) && h->state == FMI_RULE_INSTANTIATED) {
        snprintf(why, why_size, "a built model in state instantiated");
        return 0;
    }
    if (!isfinite(h->start_time) || !isfinite(h->t_end)) {
        snprintf(why, why_size, "start time or step end is not finite");
        return 0;
    }
    return 1;
}

#endif
