/* CRC-32C (Castagnoli): poly 0x1EDC6F41 (reflected 0x82F63B78), init 0xFFFFFFFF, refin/refout,
 * xorout 0xFFFFFFFF. Check value for "123456789": 0xE3069283. Table-free nibble implementation
 * (64-byte table) so it fits the firmware without a 1 KiB table. */
#ifndef FRINGE_CRC32C_H
#define FRINGE_CRC32C_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PROTO_CRC32C_CHECK 0xE3069283u

/* One-shot CRC of `len` bytes. */
uint32_t proto_crc32c(const void *data, size_t len);
/* Incremental: start with state = proto_crc32c_init(), update, then finish. */
uint32_t proto_crc32c_init(void);
uint32_t proto_crc32c_update(uint32_t state, const void *data, size_t len);
uint32_t proto_crc32c_final(uint32_t state);

#ifdef __cplusplus
}
#endif

#endif
