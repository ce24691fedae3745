/* fw_patch: writes image_length and the CRC-32C into the header of a linked firmware .bin
 * (common/include/fringe/image_header.h), then verifies the result.
 *   fw_patch IN.bin OUT.bin [--target stm32f4|qemu]
 * Exit status 0 on success; on error one line on stderr naming the file and the problem. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fringe/image_header.h"

#define MAX_IMAGE (1024u * 1024u)

int main(int argc, char **argv) {
    if (argc != 3 && !(argc == 5 && strcmp(argv[3], "--target") == 0)) {
        fprintf(stderr, "usage: fw_patch IN.bin OUT.bin [--target stm32f4|qemu]\n");
        return 2;
    }
    unsigned want_target = 0;
    if (argc == 5) {
        if (strcmp(argv[4], "stm32f4") == 0)
            want_target = FW_IMAGE_TARGET_STM32F4;
        else if (strcmp(argv[4], "qemu") == 0)
            want_target = FW_IMAGE_TARGET_QEMU;
        else {
            fprintf(stderr, "fw_patch: unknown target '%s' (stm32f4 or qemu)\n", argv[4]);
            return 2;
        }
    }
    FILE *f = fopen(argv[1], "rb");
    if (!f) {
        fprintf(stderr, "fw_patch: %s: %s\n", argv[1], strerror(errno));
        return 1;
    }
    static unsigned char buf[MAX_IMAGE + 1];
    size_t n = fread(buf, 1, sizeof(buf), f);
    fclose(f);
    if (n > MAX_IMAGE) {
        fprintf(stderr, "fw_patch: %s: larger than %u bytes\n", argv[1], MAX_IMAGE);
        return 1;
    }
    fw_image_status_t st = fw_image_patch(buf, n);
    if (st != FW_IMAGE_OK) {
        fprintf(stderr, "fw_patch: %s: %s\n", argv[1], fw_image_status_str(st));
        return 1;
    }
    fw_image_header_t h;
    st = fw_image_verify(buf, n, &h);
    if (st != FW_IMAGE_OK) {
        fprintf(stderr, "fw_patch: %s: %s after patching\n", argv[1], fw_image_status_str(st));
        return 1;
    }
    if (want_target && h.target != want_target) {
        fprintf(stderr, "fw_patch: %s: header target %u, expected %u\n", argv[1],
                (unsigned)h.target, want_target);
        return 1;
    }
    f = fopen(argv[2], "wb");
    if (!f || fwrite(buf, 1, n, f) != n || fclose(f) != 0) {
        fprintf(stderr, "fw_patch: %s: cannot write: %s\n", argv[2], strerror(errno));
        return 1;
    }
    printf("fw_patch: %s: %zu bytes, crc32c 0x%08x, build '%s'\n", argv[2], n,
           (unsigned)h.image_crc, h.build_id);
    return 0;
}
