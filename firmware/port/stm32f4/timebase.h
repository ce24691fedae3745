/* Wrap arithmetic of the 64-bit timebase built on a 32-bit hardware counter. Pure functions,
 * no register access, so the host unit tests cover every wrap case. */
#ifndef FRINGE_STM32F4_TIMEBASE_H
#define FRINGE_STM32F4_TIMEBASE_H

#include <stdbool.h>
#include <stdint.h>

/**
 * Combines the software high word `hi` (overflows counted by the update interrupt), a counter
 * reading `lo` and the update flag `uif` read AFTER `lo`, all with interrupts masked.
 * A set flag with a small `lo` means the counter wrapped before `lo` was read but the interrupt
 * has not counted it yet; a set flag with a large `lo` means `lo` was read just before the wrap.
 */
static inline uint64_t timebase_compose(uint32_t hi, uint32_t lo, bool uif) {
    if (uif && lo < 0x80000000u)
        hi++;
    return ((uint64_t)hi << 32) | lo;
}

/**
 * Extends a 32-bit capture (or compare) value `cap` taken at most 2^32 - 1 ticks before `now`
 * to 64 bits: the capture lies (now_lo - cap) mod 2^32 ticks in the past.
 */
static inline uint64_t timebase_extend_past(uint64_t now, uint32_t cap) {
    uint32_t age = (uint32_t)now - cap;
    return now - age;
}

/**
 * Read-based extension (no update interrupt): `*state` holds the last 64-bit value; a new
 * counter reading `lo` that is smaller than the last low word is a wrap. Correct as long as
 * successive calls are less than 2^32 ticks apart.
 */
static inline uint64_t timebase_track(uint64_t *state, uint32_t lo) {
    uint64_t next = (*state & ~(uint64_t)0xFFFFFFFFu) | lo;
    if (lo < (uint32_t)*state)
        next += (uint64_t)1 << 32;
    *state = next;
    return next;
}

/** Ticks from `now` until `at` (0 when `at` is not in the future), saturated to 32 bits. */
static inline uint32_t timebase_until(uint64_t now, uint64_t at) {
    if (at <= now)
        return 0;
    uint64_t d = at - now;
    return d > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)d;
}

#endif
