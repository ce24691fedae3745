// DfuSe programmer (dfuse.hpp): ST AN3156 command set on top of DFU 1.1.
#include "flash/dfuse.hpp"

#include <cstring>
#include <sstream>

namespace fringe::flash {

namespace {
constexpr std::size_t XFER = 2048; // wTransferSize of the STM32F4 ROM
} // namespace

std::string DfuseProgrammer::status_text(std::uint8_t s) {
    static const char *const names[] = {
        "OK",      "errTARGET", "errFILE",    "errWRITE",     "errERASE",    "errCHECK_ERASED",
        "errPROG", "errVERIFY", "errADDRESS", "errNOTDONE",   "errFIRMWARE", "errVENDOR",
        "errUSBR", "errPOR",    "errUNKNOWN", "errSTALLEDPKT"};
    if (s < sizeof(names) / sizeof(names[0]))
        return names[s];
    return "status " + std::to_string(s);
}

FlashLayout parse_dfuse_layout(const std::string &text) {
    // "@Name /0xADDR/NN*SSSKg,NN*SSSKg"
    auto bad = [&](const std::string &why) {
        return Error("DFU memory layout '" + text + "': " + why);
    };
    std::size_t s1 = text.find('/');
    std::size_t s2 = s1 == std::string::npos ? s1 : text.find('/', s1 + 1);
    if (text.empty() || text[0] != '@' || s2 == std::string::npos)
        throw bad("not a DfuSe memory description");
    FlashLayout l;
    l.sector_sizes.clear();
    try {
        l.base = (std::uint32_t)std::stoul(text.substr(s1 + 1, s2 - s1 - 1), nullptr, 16);
    } catch (const std::exception &) {
        throw bad("bad start address");
    }
    std::stringstream ss(text.substr(s2 + 1));
    std::string part;
    while (std::getline(ss, part, ',')) {
        std::size_t star = part.find('*');
        if (star == std::string::npos)
            throw bad("sector group '" + part + "' has no '*'");
        unsigned count = 0, size = 0;
        char unit = 0;
        try {
            count = (unsigned)std::stoul(part.substr(0, star));
            std::size_t used = 0;
            size = (unsigned)std::stoul(part.substr(star + 1), &used);
            unit = part.size() > star + 1 + used ? part[star + 1 + used] : ' ';
        } catch (const std::exception &) {
            throw bad("bad sector group '" + part + "'");
        }
        std::uint32_t mult = unit == 'K' ? 1024u : unit == 'M' ? 1024u * 1024u : 1u;
        if (count == 0 || count > 64 || size == 0)
            throw bad("bad sector group '" + part + "'");
        for (unsigned k = 0; k < count; k++)
            l.sector_sizes.push_back(size * mult);
    }
    if (l.sector_sizes.empty())
        throw bad("no sectors");
    l.reserved_first =
        (unsigned)l.sector_sizes.size() >= 12 ? 11u : (unsigned)l.sector_sizes.size();
    return l;
}

DfuStatus DfuseProgrammer::get_status() {
    std::uint8_t b[6] = {};
    std::size_t n = t_.control_in(DFU_GETSTATUS, 0, b, 6);
    if (n != 6)
        throw Error("DFU GETSTATUS returned " + std::to_string(n) + " bytes instead of 6");
    DfuStatus st;
    st.status = b[0];
    st.poll_ms = (unsigned)b[1] | ((unsigned)b[2] << 8) | ((unsigned)b[3] << 16);
    st.state = b[4];
    return st;
}

void DfuseProgrammer::to_idle() {
    DfuStatus st = get_status();
    if (st.state == DFU_STATE_ERROR) {
        t_.control_out(DFU_CLRSTATUS, 0, nullptr, 0);
        st = get_status();
    }
    if (st.state != DFU_STATE_IDLE) {
        t_.control_out(DFU_ABORT, 0, nullptr, 0);
        st = get_status();
    }
    if (st.state != DFU_STATE_IDLE)
        throw Error("DFU device does not return to dfuIDLE (state " + std::to_string(st.state) +
                    ", " + status_text(st.status) + ")");
}

void DfuseProgrammer::wait_idle(const char *what, std::uint8_t want_state) {
    for (int polls = 0; polls < 10000; polls++) {
        DfuStatus st = get_status();
        if (st.status != 0)
            throw Error(std::string("DFU ") + what + " failed: " + status_text(st.status) +
                        " (state " + std::to_string(st.state) + ")");
        if (st.state == want_state)
            return;
        if (st.state != DFU_STATE_DNBUSY && st.state != DFU_STATE_DNLOAD_SYNC)
            throw Error(std::string("DFU ") + what + ": unexpected state " +
                        std::to_string(st.state));
        t_.sleep_ms(st.poll_ms);
    }
    throw Error(std::string("DFU ") + what + ": device stays busy");
}

void DfuseProgrammer::command(std::uint8_t cmd, std::uint32_t addr, const char *what) {
    std::uint8_t b[5] = {cmd, (std::uint8_t)addr, (std::uint8_t)(addr >> 8),
                         (std::uint8_t)(addr >> 16), (std::uint8_t)(addr >> 24)};
    t_.control_out(DFU_DNLOAD, 0, b, 5);
    wait_idle(what, DFU_STATE_DNLOAD_IDLE);
}

void DfuseProgrammer::program(const FirmwareImage &img, bool leave) {
    FlashLayout layout = parse_dfuse_layout(t_.memory_layout());
    FlashLayout want;
    if (layout.base != want.base || layout.sector_sizes != want.sector_sizes)
        throw Error("wrong chip: the DFU device's flash ('" + t_.memory_layout() +
                    "') is not that of an STM32F405/407 with 1 MiB");
    check_image(img, FW_IMAGE_TARGET_STM32F4, layout); // again, against the device's layout
    const std::uint32_t len = (std::uint32_t)img.bytes.size();
    std::vector<unsigned> sectors = layout.sectors_for(len);

    to_idle();
    for (std::size_t k = 0; k < sectors.size(); k++) {
        if (progress_)
            progress_(ctx_, "erase", k, sectors.size());
        command(DFUSE_CMD_ERASE, layout.sector_address(sectors[k]), "erase");
    }
    if (progress_)
        progress_(ctx_, "erase", sectors.size(), sectors.size());

    command(DFUSE_CMD_SET_ADDRESS, layout.base, "set address");
    const std::size_t blocks = (len + XFER - 1) / XFER;
    for (std::size_t b = 0; b < blocks; b++) {
        std::size_t off = b * XFER;
        std::size_t n = std::min(XFER, (std::size_t)len - off);
        if (progress_)
            progress_(ctx_, "write", off, len);
        t_.control_out(DFU_DNLOAD, (std::uint16_t)(2 + b), img.bytes.data() + off,
                       (std::uint16_t)n);
        wait_idle("write", DFU_STATE_DNLOAD_IDLE);
    }
    if (progress_)
        progress_(ctx_, "write", len, len);

    // Read back: UPLOAD from dfuIDLE with the address pointer at the base.
    command(DFUSE_CMD_SET_ADDRESS, layout.base, "set address");
    t_.control_out(DFU_ABORT, 0, nullptr, 0);
    std::vector<std::uint8_t> back(XFER);
    for (std::size_t b = 0; b < blocks; b++) {
        std::size_t off = b * XFER;
        std::size_t n = std::min(XFER, (std::size_t)len - off);
        if (progress_)
            progress_(ctx_, "verify", off, len);
        std::size_t got =
            t_.control_in(DFU_UPLOAD, (std::uint16_t)(2 + b), back.data(), (std::uint16_t)n);
        if (got != n)
            throw Error("verify: read back " + std::to_string(got) + " bytes at offset " +
                        std::to_string(off) + " instead of " + std::to_string(n));
        if (std::memcmp(back.data(), img.bytes.data() + off, n) != 0) {
            std::size_t i = 0;
            while (back[i] == img.bytes[off + i])
                i++;
            char msg[160];
            std::snprintf(msg, sizeof msg,
                          "verify mismatch at 0x%08x: flash holds 0x%02x, image has 0x%02x",
                          (unsigned)(layout.base + off + i), back[i], img.bytes[off + i]);
            throw Error(msg);
        }
    }
    if (progress_)
        progress_(ctx_, "verify", len, len);
    t_.control_out(DFU_ABORT, 0, nullptr, 0);
    if (!leave)
        return;
    // Leave: address pointer at the start, zero-length DNLOAD, GETSTATUS starts the manifest
    // (the ROM then resets into the application; it may vanish before answering).
    command(DFUSE_CMD_SET_ADDRESS, layout.base, "set address");
    t_.control_out(DFU_DNLOAD, 0, nullptr, 0);
    try {
        (void)get_status();
    } catch (const DeviceGone &) {
    }
}

} // namespace fringe::flash
