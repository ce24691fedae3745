/* The specification's tables against the code's single lists: common/PROTOCOL.md §4.0 (message
 * types: code, direction, layout, sizes), §5 (status codes, names, detail kinds) and its detail
 * kinds, read from the Markdown and compared both ways (every row has an entry, every entry a
 * row). The spec file is found through FRINGE_SPEC_FILE (set by common/common.mk); a missing or
 * unreadable spec fails the test. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "fringe/proto.h"
#include "fringe/status.h"

#ifndef FRINGE_SPEC_FILE
#define FRINGE_SPEC_FILE "common/PROTOCOL.md"
#endif

#define MAX_ROWS 64
#define MAX_COLS 10
typedef struct {
    char cell[MAX_COLS][160];
    int ncols;
} row_t;

/* Reads the table that follows the line "<!-- table: NAME -->": its data rows (header and
 * separator skipped), cells trimmed. Returns the row count; fails the test when absent. */
static int read_table(const char *name, row_t *rows) {
    FILE *f = fopen(FRINGE_SPEC_FILE, "r");
    if (!f)
        fail_msg("cannot open the specification %s", FRINGE_SPEC_FILE);
    char marker[96], line[1024];
    snprintf(marker, sizeof marker, "<!-- table: %s -->", name);
    bool in = false;
    int n = 0, seen = 0;
    while (fgets(line, sizeof line, f)) {
        if (!in) {
            in = strstr(line, marker) != NULL;
            continue;
        }
        if (line[0] != '|')
            break;
        if (seen++ < 2)
            continue; /* header, separator */
        row_t *r = &rows[n];
        memset(r, 0, sizeof *r);
        char *p = line + 1;
        while (*p && *p != '\n' && r->ncols < MAX_COLS) {
            char *bar = strchr(p, '|');
            if (!bar)
                break;
            *bar = 0;
            while (*p == ' ')
                p++;
            size_t len = strlen(p);
            while (len && p[len - 1] == ' ')
                p[--len] = 0;
            strncpy(r->cell[r->ncols], p, sizeof r->cell[0] - 1u); /* cells are short */
            r->ncols++;
            p = bar + 1;
        }
        if (++n == MAX_ROWS)
            break;
    }
    fclose(f);
    if (!in)
        fail_msg("%s: no table marked '%s'", FRINGE_SPEC_FILE, marker);
    if (n == 0)
        fail_msg("%s: table '%s' has no rows", FRINGE_SPEC_FILE, name);
    return n;
}

static const char *dir_name(proto_dir_t d) {
    return d == PROTO_DIR_REQUEST ? "request" : "device";
}

static const char *layout_name(proto_layout_t l) {
    return l == PROTO_LAYOUT_FIXED ? "fixed" : l == PROTO_LAYOUT_ARRAY ? "array" : "text";
}

static void messages_match_the_list(void **state) {
    (void)state;
    static row_t rows[MAX_ROWS];
    int n = read_table("messages", rows);
    size_t count = 0;
    const proto_msg_info_t *tab = proto_msg_table(&count);
    assert_int_equal((size_t)n, count); /* every entry documented, nothing else */
    for (int i = 0; i < n; i++) {
        const row_t *r = &rows[i];
        assert_int_equal(r->ncols, 9);
        unsigned code = (unsigned)strtoul(r->cell[0], NULL, 16);
        const proto_msg_info_t *m = proto_msg_info((uint8_t)code);
        if (!m)
            fail_msg("spec row %s %s: no such type in PROTO_MESSAGES", r->cell[0], r->cell[1]);
        assert_string_equal(r->cell[1], m->name);
        assert_string_equal(r->cell[2], dir_name(m->dir));
        assert_string_equal(r->cell[3], layout_name(m->layout));
        assert_int_equal(atoi(r->cell[4]), m->size);
        assert_int_equal(atoi(r->cell[5]), m->elem);
        assert_int_equal(atoi(r->cell[6]), m->max_elems);
        assert_int_equal(atoi(r->cell[7]), m->response);
        if (strcmp(r->cell[8], m->retry ? "yes" : "no"))
            fail_msg("spec row %s %s: retry '%s', PROTO_MESSAGES says %s", r->cell[0], r->cell[1],
                     r->cell[8], m->retry ? "yes" : "no");
        if (m->retry && m->dir != PROTO_DIR_REQUEST)
            fail_msg("%s: only a request can be retried", m->name);
        assert_string_equal(proto_type_str(m->type), m->name);
        assert_int_equal(proto_type_is_request(m->type), m->dir == PROTO_DIR_REQUEST);
    }
    /* the list's own consistency: codes unique, PROTO_MSG_MAX the largest, and each check
     * refuses one byte less than the minimum (where there is a minimum) */
    unsigned max = 0;
    for (size_t i = 0; i < count; i++) {
        if (tab[i].type > max)
            max = tab[i].type;
        for (size_t j = i + 1; j < count; j++)
            assert_int_not_equal(tab[i].type, tab[j].type);
        uint16_t detail = 0;
        static const uint8_t zeros[PROTO_MAX_PAYLOAD];
        if (tab[i].size > 0)
            assert_int_equal(tab[i].check(zeros, tab[i].size - 1u, &detail), PROTO_ERR_LENGTH);
    }
    assert_int_equal(max, PROTO_MSG_MAX);
}

static void statuses_match_the_list(void **state) {
    (void)state;
    static row_t rows[MAX_ROWS];
    int n = read_table("statuses", rows);
    int listed = 0;
    for (unsigned c = 0; c < 0x10000u; c++)
        listed += proto_status_known((uint16_t)c) != 0;
    assert_int_equal(n, listed);
    for (int i = 0; i < n; i++) {
        const row_t *r = &rows[i];
        assert_int_equal(r->ncols, 4);
        unsigned code = (unsigned)atoi(r->cell[0]);
        if (!proto_status_known((uint16_t)code))
            fail_msg("spec status %u (%s) is not in PROTO_STATUSES", code, r->cell[1]);
        assert_string_equal(r->cell[1], proto_status_name((uint16_t)code));
        assert_string_equal(r->cell[3], proto_detail_name(proto_status_detail((uint16_t)code)));
    }
}

static void detail_kinds_match_the_list(void **state) {
    (void)state;
    static row_t rows[MAX_ROWS];
    int n = read_table("details", rows);
    assert_int_equal(n, PROTO_DETAIL_KINDS);
    for (int i = 0; i < n; i++)
        assert_string_equal(rows[i].cell[0], proto_detail_name((proto_detail_t)i));
}

/* The checks return the offending field's offset for every field with a domain. */
static void field_checks_name_offsets(void **state) {
    (void)state;
    uint8_t p[PROTO_MAX_PAYLOAD];
    uint16_t d = 0xFFFF;
    memset(p, 0, sizeof p);
    /* SEQ_CHUNK: count 0 -> 2, count 86 -> 2, reserved flag of step 2 -> 30, length */
    p[2] = 0;
    assert_int_equal(proto_check_SEQ_CHUNK(p, 4 + 12, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 2);
    p[2] = 86;
    assert_int_equal(proto_check_SEQ_CHUNK(p, 4 + 12 * 86, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 2);
    p[2] = 3;
    assert_int_equal(proto_check_SEQ_CHUNK(p, 4 + 12 * 3 + 1, &d), PROTO_ERR_LENGTH);
    assert_int_equal(d, 4 + 12 * 3);
    p[4 + 2 * 12 + 2] = 0x10;
    assert_int_equal(proto_check_SEQ_CHUNK(p, 4 + 12 * 3, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 30);
    p[4 + 2 * 12 + 2] = 0;
    p[0] = 0xFF;
    p[1] = 0xFF; /* first_step 65535 + 3 */
    assert_int_equal(proto_check_SEQ_CHUNK(p, 4 + 12 * 3, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 0);
    memset(p, 0, sizeof p);
    /* SEQ_BEGIN mode, HELLO host_max_payload, REBOOT key */
    p[2] = 2;
    assert_int_equal(proto_check_SEQ_BEGIN(p, 16, &d), PROTO_ERR_MODE);
    assert_int_equal(d, 2);
    assert_int_equal(proto_check_SEQ_BEGIN(p, 15, &d), PROTO_ERR_LENGTH);
    assert_int_equal(d, 16);
    memset(p, 0, sizeof p);
    p[0] = 63;
    assert_int_equal(proto_check_HELLO(p, 2, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 0);
    assert_int_equal(proto_check_REBOOT_BOOT(p, 4, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 0);
    /* device messages: EVENT flags of record 1, LOG NUL in the text, EVENT_LOSS totals */
    memset(p, 0, sizeof p);
    p[4] = 2;
    p[8 + 20 + 16] = PROTO_EVT_STROBE_OK | PROTO_EVT_STROBE_MISSING;
    assert_int_equal(proto_check_EVENT(p, 8 + 40, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 8 + 20 + 16);
    memset(p, 'a', 20);
    p[0] = 1;
    p[15] = 0;
    assert_int_equal(proto_check_LOG(p, 20, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 15);
    memset(p, 0, sizeof p);
    p[0] = 5; /* lost 5, total 0 */
    assert_int_equal(proto_check_EVENT_LOSS(p, 16, &d), PROTO_ERR_FIELD);
    assert_int_equal(d, 8);
    /* trailing bytes of fixed-size payloads are ignored by every check */
    size_t count = 0;
    const proto_msg_info_t *tab = proto_msg_table(&count);
    for (size_t i = 0; i < count; i++) {
        if (tab[i].layout != PROTO_LAYOUT_FIXED)
            continue;
        memset(p, 0, sizeof p);
        proto_status_t exact = tab[i].check(p, tab[i].size, &d);
        uint16_t d_exact = d;
        assert_int_equal(tab[i].check(p, tab[i].size + 7u, &d), exact);
        assert_int_equal(d, d_exact);
    }
}

/* §4.13's CONFIG field table against PROTO_CONFIG_FIELDS: offset, size and name, both ways. */
static void config_fields_match_the_list(void **state) {
    (void)state;
    static const struct {
        const char *name;
        unsigned off, size;
    } fields[] = {
#define X_FIELD(name, off, size) {#name, off, size},
        PROTO_CONFIG_FIELDS(X_FIELD)
#undef X_FIELD
    };
    const size_t nfields = sizeof fields / sizeof fields[0];
    row_t rows[MAX_ROWS];
    int n = read_table("config", rows);
    assert_int_equal((size_t)n, nfields);
    unsigned end = 0;
    for (size_t i = 0; i < nfields; i++) {
        const row_t *r = &rows[i];
        if (r->ncols < 3)
            fail_msg("config row %zu: %d cells, want off | size | field", i, r->ncols);
        unsigned off = (unsigned)strtoul(r->cell[0], NULL, 10);
        unsigned size = (unsigned)strtoul(r->cell[1], NULL, 10);
        if (strcmp(r->cell[2], fields[i].name) || off != fields[i].off || size != fields[i].size)
            fail_msg("config field %zu: spec says %s at %u (%u bytes), PROTO_CONFIG_FIELDS says "
                     "%s at %u (%u bytes)",
                     i, r->cell[2], off, size, fields[i].name, fields[i].off, fields[i].size);
        assert_int_equal(fields[i].off, end); /* contiguous */
        end += fields[i].size;
    }
    assert_int_equal(end, PROTO_CONFIG_SIZE);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(messages_match_the_list),      cmocka_unit_test(statuses_match_the_list),
        cmocka_unit_test(detail_kinds_match_the_list),  cmocka_unit_test(field_checks_name_offsets),
        cmocka_unit_test(config_fields_match_the_list),
    };
    return cmocka_run_group_tests_name("PROTOCOL.md tables against the code", tests, NULL, NULL);
}
