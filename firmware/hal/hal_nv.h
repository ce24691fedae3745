/*
 * Non-volatile settings: one small opaque blob (the core's configuration) that survives reset.
 * The core versions and checksums the blob itself; the port only stores bytes.
 */
#ifndef FRINGE_HAL_NV_H
#define FRINGE_HAL_NV_H

#include "hal/hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Largest blob a port must be able to store, in bytes. */
#define HAL_NV_MAX_BYTES 256u

/**
 * Reads the stored blob into `buf` (capacity `cap`), setting `*len` to its size.
 * Returns HAL_OK; HAL_ERR_EMPTY when nothing was ever stored; HAL_ERR_IO on a read failure or
 * when the stored blob is larger than `cap`.
 */
hal_status_t hal_nv_read(uint8_t *buf, size_t cap, size_t *len);

/**
 * Replaces the stored blob with `len` bytes (len <= HAL_NV_MAX_BYTES). May take milliseconds
 * (flash erase); the core calls it only while no sequence runs. Returns HAL_OK, HAL_ERR_ARG
 * for a too large blob, HAL_ERR_IO when the write or its verification failed.
 */
hal_status_t hal_nv_write(const uint8_t *buf, size_t len);

#ifdef __cplusplus
}
#endif

#endif
