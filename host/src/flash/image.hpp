// Firmware images for the controller: loading a .bin, checking its header (magic, version,
// target, length, CRC-32C; common/include/fringe/image_header.h) and the STM32F405/407 flash
// layout it is written to. Everything is checked before a single byte is erased.
#pragma once

#include "core/error.hpp"
#include "fringe/image_header.h"

#include <cstdint>
#include <string>
#include <vector>

namespace fringe::flash {

struct FirmwareImage {
    std::string path;
    std::vector<std::uint8_t> bytes;
    fw_image_header_t header{};
};

// The flash of an STM32F405/407 with 1 MiB: sectors 0-3 16 KiB, 4 64 KiB, 5-11 128 KiB from
// 0x08000000. Sector 11 holds the controller's settings and is never erased by the flasher.
struct FlashLayout {
    std::uint32_t base = 0x08000000u;
    std::vector<std::uint32_t> sector_sizes{16384,  16384,  16384,  16384,  65536,  131072,
                                            131072, 131072, 131072, 131072, 131072, 131072};
    unsigned reserved_first = 11; // sectors from here on are not for the image
    // Sector indices covering [base, base + length); throws Error past the image area.
    std::vector<unsigned> sectors_for(std::uint32_t length) const;
    std::uint32_t sector_address(unsigned index) const;
    std::uint32_t image_capacity() const;
};

// Checks a whole image held in memory; throws Error "<name>: <problem>" (with the numbers).
void check_image(const FirmwareImage &img, fw_image_target_t target, const FlashLayout &layout);
// Reads and checks an image file.
FirmwareImage load_image(const std::string &path,
                         fw_image_target_t target = FW_IMAGE_TARGET_STM32F4,
                         const FlashLayout &layout = FlashLayout{});

// Progress reporting: called with bytes done and total for a phase ("erase", "write", "verify").
using Progress = void (*)(void *ctx, const char *phase, std::size_t done, std::size_t total);

} // namespace fringe::flash
