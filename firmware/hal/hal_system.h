/*
 * System: reset cause, reset, and entry into the ROM bootloader (firmware update).
 */
#ifndef FRINGE_HAL_SYSTEM_H
#define FRINGE_HAL_SYSTEM_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Why the controller last started. */
typedef enum {
    HAL_RESET_POWER_ON = 0, /**< power-on or an unknown cause */
    HAL_RESET_PIN,          /**< external reset pin */
    HAL_RESET_SOFTWARE,     /**< hal_system_reset() */
    HAL_RESET_WATCHDOG,     /**< the watchdog expired */
} hal_reset_cause_t;

/** Identity of the board, reported to the host in INFO. */
typedef struct {
    char board[17];        /**< board name, NUL-terminated ("stm32f4-disco", "sim") */
    uint32_t capabilities; /**< PROTO_CAP_* bits of fringe/proto.h (link kind, sim, ...) */
    uint8_t uid[12];       /**< unique device id (zeros when the chip has none) */
    uint32_t build_id;     /**< build identifier of the image (0 when unknown) */
} hal_board_info_t;

/** Fills `info` with this board's identity. */
void hal_system_info(hal_board_info_t *info);

/** The cause of the last reset (read once at boot; stable afterwards). */
hal_reset_cause_t hal_system_reset_cause(void);

/**
 * Resets the controller after the transport has had the chance to send pending bytes.
 * On hardware this does not return; a port that cannot reset (the host simulation) restarts
 * the core with core_init() once the current core_task() call returns.
 */
void hal_system_reset(void);

/**
 * Leaves the firmware for the ROM bootloader (e.g. USB DFU), with every output idle.
 * Same return rules as hal_system_reset(); the simulation ends the process.
 */
void hal_system_enter_bootloader(void);

#ifdef __cplusplus
}
#endif

#endif
