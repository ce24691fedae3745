/* Reader for the hex vector files in tests/vectors/ (shared by the protocol tests of the firmware
 * and the host). Lines: whitespace-separated fields; '#' starts a comment; '-' is an empty hex. */
#ifndef FRINGE_TEST_VECTORS_H
#define FRINGE_TEST_VECTORS_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdint.h>

#ifndef FRINGE_VECTOR_DIR
#define FRINGE_VECTOR_DIR "tests/vectors"
#endif

#define VEC_MAX_FIELDS 8
#define VEC_MAX_LINE 8192

typedef struct {
    char *field[VEC_MAX_FIELDS];
    int nfields;
    char line[VEC_MAX_LINE];
} vec_line_t;

static inline FILE *vec_open(const char *name) {
    char path[512];
    snprintf(path, sizeof path, "%s/%s", FRINGE_VECTOR_DIR, name);
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "cannot open vector file %s\n", path);
        abort(); /* a test must not pass when its data is missing */
    }
    return f;
}

/* Next non-comment line; returns 0 at end of file. */
static inline int vec_next(FILE *f, vec_line_t *v) {
    while (fgets(v->line, sizeof v->line, f)) {
        if (v->line[0] == '#' || v->line[0] == '\n')
            continue;
        v->nfields = 0;
        for (char *tok = strtok(v->line, " \t\r\n"); tok && v->nfields < VEC_MAX_FIELDS;
             tok = strtok(NULL, " \t\r\n"))
            v->field[v->nfields++] = tok;
        return 1;
    }
    return 0;
}

/* Parses hex into out (cap bytes); returns the byte count, or -1 on bad hex / overflow. */
static inline long vec_hex(const char *hex, uint8_t *out, size_t cap) {
    if (strcmp(hex, "-") == 0)
        return 0;
    size_t n = strlen(hex);
    if (n % 2 || n / 2 > cap)
        return -1;
    for (size_t i = 0; i < n / 2; i++) {
        unsigned v;
        if (sscanf(hex + 2 * i, "%2x", &v) != 1)
            return -1;
        out[i] = (uint8_t)v;
    }
    return (long)(n / 2);
}

#endif
