/* Firmware image header: decoding, CRC, verification and post-link patching (image_header.h). */
#include "fringe/image_header.h"

#include "fringe/crc32c.h"

#include <string.h>

static uint32_t get_le32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint16_t get_le16(const uint8_t *p) {
    return (uint16_t)(p[0] | (p[1] << 8));
}

static void put_le32(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

const char *fw_image_status_str(fw_image_status_t status) {
    switch (status) {
        case FW_IMAGE_OK:
            return "ok";
        case FW_IMAGE_ERR_SHORT:
            return "file too short to hold an image header";
        case FW_IMAGE_ERR_MAGIC:
            return "no fringe image header (bad magic)";
        case FW_IMAGE_ERR_HEADER_VERSION:
            return "unsupported image header version or size";
        case FW_IMAGE_ERR_LENGTH:
            return "image length in the header differs from the file size";
        case FW_IMAGE_ERR_CRC:
            return "image CRC mismatch (corrupted image)";
        case FW_IMAGE_ERR_UNPATCHED:
            return "image length and CRC were never patched in (use the .bin from the build)";
        case FW_IMAGE_ERR_BUILD_ID:
            return "build id is not NUL-terminated";
    }
    return "unknown image status";
}

fw_image_status_t fw_image_header_read(const uint8_t *image, size_t len, fw_image_header_t *out) {
    if (image == NULL || len < (size_t)FW_IMAGE_HEADER_OFFSET + FW_IMAGE_HEADER_SIZE)
        return FW_IMAGE_ERR_SHORT;
    const uint8_t *h = image + FW_IMAGE_HEADER_OFFSET;
    fw_image_header_t hdr;
    hdr.magic = get_le32(h + FW_IMAGE_OFF_MAGIC);
    if (hdr.magic != FW_IMAGE_MAGIC)
        return FW_IMAGE_ERR_MAGIC;
    hdr.header_version = get_le16(h + FW_IMAGE_OFF_HEADER_VERSION);
    hdr.header_size = get_le16(h + FW_IMAGE_OFF_HEADER_SIZE);
    if (hdr.header_version != FW_IMAGE_HEADER_VERSION || hdr.header_size != FW_IMAGE_HEADER_SIZE)
        return FW_IMAGE_ERR_HEADER_VERSION;
    hdr.fw_version = get_le32(h + FW_IMAGE_OFF_FW_VERSION);
    hdr.target = get_le32(h + FW_IMAGE_OFF_TARGET);
    hdr.load_address = get_le32(h + FW_IMAGE_OFF_LOAD_ADDRESS);
    hdr.image_length = get_le32(h + FW_IMAGE_OFF_LENGTH);
    hdr.image_crc = get_le32(h + FW_IMAGE_OFF_CRC);
    memcpy(hdr.build_id, h + FW_IMAGE_OFF_BUILD_ID, FW_IMAGE_BUILD_ID_LEN);
    if (memchr(hdr.build_id, 0, FW_IMAGE_BUILD_ID_LEN) == NULL)
        return FW_IMAGE_ERR_BUILD_ID;
    hdr.reserved = get_le32(h + FW_IMAGE_OFF_RESERVED);
    if (out != NULL)
        *out = hdr;
    return FW_IMAGE_OK;
}

uint32_t fw_image_crc(const uint8_t *image, size_t len) {
    static const uint8_t zero[4] = {0, 0, 0, 0};
    const size_t crc_at = (size_t)FW_IMAGE_HEADER_OFFSET + FW_IMAGE_OFF_CRC;
    uint32_t s = proto_crc32c_init();
    if (len <= crc_at)
        return proto_crc32c_final(proto_crc32c_update(s, image, len));
    s = proto_crc32c_update(s, image, crc_at);
    s = proto_crc32c_update(s, zero, (len - crc_at) < 4u ? (len - crc_at) : 4u);
    if (len > crc_at + 4u)
        s = proto_crc32c_update(s, image + crc_at + 4u, len - crc_at - 4u);
    return proto_crc32c_final(s);
}

fw_image_status_t fw_image_verify(const uint8_t *image, size_t len, fw_image_header_t *out) {
    fw_image_header_t hdr;
    fw_image_status_t st = fw_image_header_read(image, len, &hdr);
    if (st != FW_IMAGE_OK)
        return st;
    if (out != NULL)
        *out = hdr;
    if (hdr.image_length == 0 && hdr.image_crc == 0)
        return FW_IMAGE_ERR_UNPATCHED;
    if ((size_t)hdr.image_length != len)
        return FW_IMAGE_ERR_LENGTH;
    if (fw_image_crc(image, len) != hdr.image_crc)
        return FW_IMAGE_ERR_CRC;
    return FW_IMAGE_OK;
}

fw_image_status_t fw_image_patch(uint8_t *image, size_t len) {
    fw_image_status_t st = fw_image_header_read(image, len, NULL);
    if (st != FW_IMAGE_OK)
        return st;
    if (len > 0xFFFFFFFFu)
        return FW_IMAGE_ERR_LENGTH;
    uint8_t *h = image + FW_IMAGE_HEADER_OFFSET;
    put_le32(h + FW_IMAGE_OFF_LENGTH, (uint32_t)len);
    put_le32(h + FW_IMAGE_OFF_CRC, fw_image_crc(image, len));
    return FW_IMAGE_OK;
}
