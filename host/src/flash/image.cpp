// Firmware image loading and checks (image.hpp).
#include "flash/image.hpp"

#include <cstdio>
#include <fstream>
#include <iterator>

namespace fringe::flash {

std::uint32_t FlashLayout::sector_address(unsigned index) const {
    std::uint32_t a = base;
    for (unsigned k = 0; k < index && k < sector_sizes.size(); k++)
        a += sector_sizes[k];
    return a;
}

std::uint32_t FlashLayout::image_capacity() const {
    return sector_address(reserved_first) - base;
}

std::vector<unsigned> FlashLayout::sectors_for(std::uint32_t length) const {
    if (length > image_capacity())
        throw Error("image of " + std::to_string(length) + " bytes does not fit the " +
                    std::to_string(image_capacity()) +
                    " bytes of flash before the settings sector");
    std::vector<unsigned> out;
    std::uint32_t covered = 0;
    for (unsigned k = 0; k < reserved_first && covered < length; k++) {
        out.push_back(k);
        covered += sector_sizes[k];
    }
    return out;
}

static std::string hex32(std::uint32_t v) {
    char b[16];
    std::snprintf(b, sizeof b, "0x%08x", (unsigned)v);
    return b;
}

void check_image(const FirmwareImage &img, fw_image_target_t target, const FlashLayout &layout) {
    fw_image_header_t h{};
    fw_image_status_t st = fw_image_verify(img.bytes.data(), img.bytes.size(), &h);
    const std::string &n = img.path;
    switch (st) {
        case FW_IMAGE_OK:
            break;
        case FW_IMAGE_ERR_LENGTH:
            throw Error(n + ": " + fw_image_status_str(st) + " (header says " +
                        std::to_string(h.image_length) + " bytes, file has " +
                        std::to_string(img.bytes.size()) + "): truncated or padded image");
        case FW_IMAGE_ERR_CRC:
            throw Error(n + ": " + fw_image_status_str(st) + " (header " + hex32(h.image_crc) +
                        ", computed " + hex32(fw_image_crc(img.bytes.data(), img.bytes.size())) +
                        ")");
        default:
            throw Error(n + ": " + fw_image_status_str(st));
    }
    if (h.target != (std::uint32_t)target)
        throw Error(n + ": image is built for target " + std::to_string(h.target) +
                    (h.target == FW_IMAGE_TARGET_QEMU ? " (QEMU)" : "") + ", not for target " +
                    std::to_string((unsigned)target) + " (the STM32F4 board)");
    if (h.load_address != layout.base)
        throw Error(n + ": image load address " + hex32(h.load_address) +
                    " is not the flash base " + hex32(layout.base));
    if (img.bytes.size() > layout.image_capacity())
        throw Error(n + ": image of " + std::to_string(img.bytes.size()) +
                    " bytes does not fit the " + std::to_string(layout.image_capacity()) +
                    " bytes of flash before the settings sector");
}

FirmwareImage load_image(const std::string &path, fw_image_target_t target,
                         const FlashLayout &layout) {
    std::ifstream f(path, std::ios::binary);
    if (!f)
        throw Error(path + ": cannot open the image file");
    FirmwareImage img;
    img.path = path;
    img.bytes.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
    if (f.bad())
        throw Error(path + ": read error");
    if (img.bytes.size() > 4u * 1024u * 1024u)
        throw Error(path + ": " + std::to_string(img.bytes.size()) +
                    " bytes is no controller image (larger than the flash)");
    check_image(img, target, layout);
    fw_image_header_read(img.bytes.data(), img.bytes.size(), &img.header);
    return img;
}

} // namespace fringe::flash
