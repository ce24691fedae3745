/* CRC-32C, reflected, four bits at a time. */
#include "fringe/crc32c.h"

static const uint32_t crc32c_nibble[16] = {
    0x00000000u, 0x105EC76Fu, 0x20BD8EDEu, 0x30E349B1u, 0x417B1DBCu, 0x5125DAD3u,
    0x61C69362u, 0x7198540Du, 0x82F63B78u, 0x92A8FC17u, 0xA24BB5A6u, 0xB21572C9u,
    0xC38D26C4u, 0xD3D3E1ABu, 0xE330A81Au, 0xF36E6F75u,
};

uint32_t proto_crc32c_init(void) {
    return 0xFFFFFFFFu;
}

uint32_t proto_crc32c_update(uint32_t state, const void *data, size_t len) {
    const uint8_t *p = (const uint8_t *)data;
    for (size_t i = 0; i < len; i++) {
        state ^= p[i];
        state = (state >> 4) ^ crc32c_nibble[state & 0x0Fu];
        state = (state >> 4) ^ crc32c_nibble[state & 0x0Fu];
    }
    return state;
}

uint32_t proto_crc32c_final(uint32_t state) {
    return state ^ 0xFFFFFFFFu;
}

uint32_t proto_crc32c(const void *data, size_t len) {
    return proto_crc32c_final(proto_crc32c_update(proto_crc32c_init(), data, len));
}
