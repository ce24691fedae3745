/* Firmware image header: the block a controller image carries at a fixed offset after its vector
 * table, so a host can check an image (magic, target, length, CRC) before erasing anything.
 *
 * Layout (64 bytes, all fields little-endian, at FW_IMAGE_HEADER_OFFSET from the image start):
 *   off  size  field
 *     0     4  magic          FW_IMAGE_MAGIC ("FRNG" read as a little-endian word)
 *     4     2  header_version FW_IMAGE_HEADER_VERSION
 *     6     2  header_size    FW_IMAGE_HEADER_SIZE
 *     8     4  fw_version     (major << 16) | (minor << 8) | patch
 *    12     4  target         fw_image_target_t
 *    16     4  load_address   where byte 0 of the image goes (0x08000000 on the STM32F4)
 *    20     4  image_length   bytes of the whole image, header included (patched after linking)
 *    24     4  image_crc      CRC-32C (crc32c.h) of all image_length bytes, computed with these
 *                             four bytes taken as zero (patched after linking)
 *    28    32  build_id       NUL-padded ASCII build identifier (version, commit, date)
 *    60     4  reserved       zero
 * The linked image holds image_length = 0 and image_crc = 0 until fw_image_patch() fills them.
 */
#ifndef FRINGE_IMAGE_HEADER_H
#define FRINGE_IMAGE_HEADER_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define FW_IMAGE_MAGIC 0x474E5246u /* bytes 'F' 'R' 'N' 'G' */
#define FW_IMAGE_HEADER_VERSION 1u
#define FW_IMAGE_HEADER_SIZE 64u
/* Byte offset of the header from the image start: after the STM32F4 vector table (98 words). */
#define FW_IMAGE_HEADER_OFFSET 0x200u
#define FW_IMAGE_BUILD_ID_LEN 32u

#define FW_IMAGE_OFF_MAGIC 0u
#define FW_IMAGE_OFF_HEADER_VERSION 4u
#define FW_IMAGE_OFF_HEADER_SIZE 6u
#define FW_IMAGE_OFF_FW_VERSION 8u
#define FW_IMAGE_OFF_TARGET 12u
#define FW_IMAGE_OFF_LOAD_ADDRESS 16u
#define FW_IMAGE_OFF_LENGTH 20u
#define FW_IMAGE_OFF_CRC 24u
#define FW_IMAGE_OFF_BUILD_ID 28u
#define FW_IMAGE_OFF_RESERVED 60u

/** Hardware an image is built for. */
typedef enum {
    FW_IMAGE_TARGET_STM32F4 = 1, /**< STM32F405/407 board */
    FW_IMAGE_TARGET_QEMU = 2,    /**< netduinoplus2 under qemu-system-arm */
} fw_image_target_t;

/** The header as the firmware places it in flash (layout above; the CPU must be little-endian). */
typedef struct {
    uint32_t magic;
    uint16_t header_version;
    uint16_t header_size;
    uint32_t fw_version;
    uint32_t target;
    uint32_t load_address;
    uint32_t image_length;
    uint32_t image_crc;
    char build_id[FW_IMAGE_BUILD_ID_LEN];
    uint32_t reserved;
} fw_image_header_t;

/* C99 compile-time size check. */
typedef char
    fw_image_header_size_check[(sizeof(fw_image_header_t) == FW_IMAGE_HEADER_SIZE) ? 1 : -1];

/** Result of checking an image. */
typedef enum {
    FW_IMAGE_OK = 0,
    FW_IMAGE_ERR_SHORT,          /**< fewer bytes than the header offset + header size */
    FW_IMAGE_ERR_MAGIC,          /**< no header magic at FW_IMAGE_HEADER_OFFSET */
    FW_IMAGE_ERR_HEADER_VERSION, /**< header_version / header_size not supported */
    FW_IMAGE_ERR_LENGTH,         /**< image_length differs from the file size */
    FW_IMAGE_ERR_CRC,            /**< image_crc does not match the bytes */
    FW_IMAGE_ERR_UNPATCHED,      /**< length and CRC still zero: image was never patched */
    FW_IMAGE_ERR_BUILD_ID,       /**< build_id not NUL-terminated within its 32 bytes */
} fw_image_status_t;

/** One-line description of a status ("CRC mismatch", ...); never NULL. */
const char *fw_image_status_str(fw_image_status_t status);

/**
 * Decodes the header fields of `image` (`len` bytes) into `out` without checking length or CRC.
 * Returns FW_IMAGE_OK, FW_IMAGE_ERR_SHORT, FW_IMAGE_ERR_MAGIC, FW_IMAGE_ERR_HEADER_VERSION or
 * FW_IMAGE_ERR_BUILD_ID.
 */
fw_image_status_t fw_image_header_read(const uint8_t *image, size_t len, fw_image_header_t *out);

/** CRC-32C of `len` image bytes with the image_crc field taken as zero (len >= header end). */
uint32_t fw_image_crc(const uint8_t *image, size_t len);

/**
 * Full check of an image file: header, image_length == len, CRC. Fills `out` when not NULL
 * (also on a length or CRC error, so callers can report the numbers).
 */
fw_image_status_t fw_image_verify(const uint8_t *image, size_t len, fw_image_header_t *out);

/**
 * Writes image_length = len and image_crc into a linked image in place.
 * Returns FW_IMAGE_OK, or the header_read() errors (nothing is changed then).
 */
fw_image_status_t fw_image_patch(uint8_t *image, size_t len);

#ifdef __cplusplus
}
#endif

#endif
