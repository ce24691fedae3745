// Simulated STM32 ROM bootloaders for tests: the device side of DfuSe (USB) and of AN3155
// (UART), byte for byte, with their error states and fault injection (a device that vanishes,
// a flash that does not keep what was written, a wrong chip, read protection).
#pragma once

#include "flash/an3155.hpp"
#include "flash/dfuse.hpp"

#include <algorithm>
#include <cstring>
#include <deque>
#include <string>
#include <vector>

namespace fringe::flash {

// DfuSe device: DFU state machine, erase / set-address commands executed on the GETSTATUS after
// the DNLOAD (as the ROM does), block addressing (pointer + (block - 2) * 2048), upload,
// manifest (the device resets and is gone).
struct FakeDfuse : DfuTransport {
    static constexpr std::uint32_t BASE = 0x08000000u, SIZE = 1024u * 1024u, XFER = 2048;
    std::vector<std::uint8_t> flash = std::vector<std::uint8_t>(SIZE, 0x00);
    std::string layout = "@Internal Flash  /0x08000000/04*016Kg,01*064Kg,07*128Kg";
    std::uint8_t state = DFU_STATE_IDLE, status = 0;
    std::uint32_t ptr = BASE;
    // pending DNLOAD (executed on the first GETSTATUS, as the ROM does)
    bool pending = false;
    std::uint16_t pend_block = 0;
    std::vector<std::uint8_t> pend_data;
    std::vector<std::uint32_t> erased;
    int blocks_written = 0, uploads = 0, sleeps = 0;
    bool manifested = false, gone = false;
    // faults
    int vanish_after_blocks = -1;
    bool corrupt_write = false, fail_erase = false;

    void check_gone() {
        if (gone)
            throw DeviceGone("fake DFU device gone");
    }
    void stall(const char *why) {
        state = DFU_STATE_ERROR;
        status = 15; // errSTALLEDPKT
        throw fringe::Error(std::string("stall: ") + why);
    }
    std::uint32_t sector_start(std::uint32_t addr, std::uint32_t *len) {
        static const std::uint32_t sizes[12] = {16384,  16384,  16384,  16384,  65536,  131072,
                                                131072, 131072, 131072, 131072, 131072, 131072};
        std::uint32_t a = BASE;
        for (std::uint32_t s : sizes) {
            if (addr == a) {
                *len = s;
                return a;
            }
            a += s;
        }
        return 0;
    }
    void execute() {
        pending = false;
        if (pend_block == 0) {
            if (pend_data.empty()) { // leave: manifest, then the ROM resets
                state = DFU_STATE_MANIFEST;
                manifested = true;
                return;
            }
            std::uint32_t addr = 0;
            if (pend_data.size() == 5)
                addr = (std::uint32_t)pend_data[1] | ((std::uint32_t)pend_data[2] << 8) |
                       ((std::uint32_t)pend_data[3] << 16) | ((std::uint32_t)pend_data[4] << 24);
            if (pend_data[0] == DFUSE_CMD_SET_ADDRESS && pend_data.size() == 5) {
                if (addr < BASE || addr >= BASE + SIZE) {
                    state = DFU_STATE_ERROR;
                    status = 8; // errADDRESS
                    return;
                }
                ptr = addr;
            } else if (pend_data[0] == DFUSE_CMD_ERASE && pend_data.size() == 5) {
                std::uint32_t len = 0;
                if (!sector_start(addr, &len) || fail_erase) {
                    state = DFU_STATE_ERROR;
                    status = fail_erase ? 4 : 8; // errERASE / errADDRESS
                    return;
                }
                std::memset(&flash[addr - BASE], 0xFF, len);
                erased.push_back(addr);
            } else {
                state = DFU_STATE_ERROR;
                status = 1; // errTARGET: unknown command
                return;
            }
        } else {
            std::uint32_t addr = ptr + (std::uint32_t)(pend_block - 2) * XFER;
            if (addr < BASE || addr + pend_data.size() > BASE + SIZE) {
                state = DFU_STATE_ERROR;
                status = 8;
                return;
            }
            for (std::size_t k = 0; k < pend_data.size(); k++)
                flash[addr - BASE + k] &= pend_data[k]; // programming only clears bits
            if (corrupt_write && blocks_written == 3)
                flash[addr - BASE + 100] ^= 0x10;
            blocks_written++;
        }
        state = DFU_STATE_DNBUSY;
    }

    void control_out(std::uint8_t req, std::uint16_t value, const std::uint8_t *data,
                     std::uint16_t len) override {
        check_gone();
        switch (req) {
            case DFU_DNLOAD:
                if (state != DFU_STATE_IDLE && state != DFU_STATE_DNLOAD_IDLE)
                    stall("DNLOAD in a wrong state");
                if (value == 0 && len == 0 && state == DFU_STATE_IDLE)
                    stall("zero-length DNLOAD in dfuIDLE");
                if (len > XFER)
                    stall("DNLOAD larger than wTransferSize");
                if (vanish_after_blocks >= 0 && value >= 2 &&
                    blocks_written >= vanish_after_blocks) {
                    gone = true;
                    check_gone();
                }
                pending = true;
                pend_block = value;
                pend_data.assign(data, data + len);
                state = DFU_STATE_DNLOAD_SYNC;
                return;
            case DFU_CLRSTATUS:
                if (state != DFU_STATE_ERROR)
                    stall("CLRSTATUS outside dfuERROR");
                state = DFU_STATE_IDLE;
                status = 0;
                return;
            case DFU_ABORT:
                if (state == DFU_STATE_ERROR || state == DFU_STATE_DNBUSY)
                    stall("ABORT in a wrong state");
                state = DFU_STATE_IDLE;
                return;
            default:
                stall("unknown OUT request");
        }
    }
    std::size_t control_in(std::uint8_t req, std::uint16_t value, std::uint8_t *buf,
                           std::uint16_t len) override {
        check_gone();
        if (req == DFU_GETSTATUS) {
            if (len < 6)
                stall("short GETSTATUS");
            if (state == DFU_STATE_DNLOAD_SYNC && pending)
                execute();
            else if (state == DFU_STATE_DNBUSY)
                state = DFU_STATE_DNLOAD_IDLE;
            else if (state == DFU_STATE_MANIFEST) {
                gone = true; // the ROM resets into the application
                check_gone();
            }
            unsigned poll = state == DFU_STATE_DNBUSY ? 25u : 0u;
            std::uint8_t r[6] = {status, (std::uint8_t)poll, 0, 0, state, 0};
            std::memcpy(buf, r, 6);
            return 6;
        }
        if (req == DFU_GETSTATE) {
            buf[0] = state;
            return 1;
        }
        if (req == DFU_UPLOAD) {
            if (state != DFU_STATE_IDLE && state != DFU_STATE_UPLOAD_IDLE)
                stall("UPLOAD in a wrong state");
            if (value < 2)
                stall("UPLOAD of a command block not simulated");
            std::uint32_t addr = ptr + (std::uint32_t)(value - 2) * XFER;
            std::size_t n = std::min<std::size_t>(len, BASE + SIZE - addr);
            std::memcpy(buf, &flash[addr - BASE], n);
            uploads++;
            state = DFU_STATE_UPLOAD_IDLE;
            return n;
        }
        stall("unknown IN request");
        return 0;
    }
    std::string memory_layout() override { return layout; }
    void sleep_ms(unsigned) override { sleeps++; }
};

// AN3155 ROM bootloader: sync, command + complement, XOR checksums, ACK/NACK, GET, GET ID,
// READ / WRITE MEMORY, EXTENDED ERASE, GO.
struct FakeRom : ByteLink {
    static constexpr std::uint32_t BASE = 0x08000000u, SIZE = 1024u * 1024u;
    std::vector<std::uint8_t> flash = std::vector<std::uint8_t>(SIZE, 0x00);
    std::deque<std::uint8_t> in, out;
    enum St {
        WAIT_SYNC,
        CMD,
        CMD_CPL,
        ADDR,
        READ_LEN,
        WRITE_LEN,
        WRITE_DATA,
        ERASE_N,
        ERASE_LIST,
        RUNNING
    } st = WAIT_SYNC;
    std::uint8_t cmd = 0;
    std::uint32_t addr = 0;
    std::size_t need = 0;
    std::vector<std::uint8_t> acc;
    std::uint16_t pid = 0x0413;
    bool read_protected = false, stop_answering = false, bad_flash = false;
    int writes = 0, stop_after_writes = -1, erases = 0;
    std::vector<unsigned> erased;
    bool jumped = false;

    void ack() { out.push_back(AN3155_ACK); }
    void nack() {
        out.push_back(AN3155_NACK);
        st = CMD;
    }
    static std::uint8_t xor_of(const std::vector<std::uint8_t> &v, std::size_t n) {
        std::uint8_t c = 0;
        for (std::size_t k = 0; k < n; k++)
            c ^= v[k];
        return c;
    }
    static std::uint32_t sector_addr(unsigned s) {
        static const std::uint32_t sizes[12] = {16384,  16384,  16384,  16384,  65536,  131072,
                                                131072, 131072, 131072, 131072, 131072, 131072};
        std::uint32_t a = BASE;
        for (unsigned k = 0; k < s; k++)
            a += sizes[k];
        return a;
    }
    void byte(std::uint8_t b) {
        switch (st) {
            case WAIT_SYNC:
                if (b == AN3155_SYNC) {
                    ack();
                    st = CMD;
                }
                return;
            case CMD:
                cmd = b;
                st = CMD_CPL;
                return;
            case CMD_CPL:
                if ((std::uint8_t)(cmd ^ b) != 0xFF)
                    return nack();
                switch (cmd) {
                    case AN3155_GET: {
                        ack();
                        const std::uint8_t cmds[] = {0x00, 0x01, 0x02, 0x11, 0x21, 0x31,
                                                     0x44, 0x63, 0x73, 0x82, 0x92};
                        out.push_back(sizeof(cmds)); // N = bytes to follow - 1 (version + commands)
                        out.push_back(0x31);
                        for (std::uint8_t c : cmds)
                            out.push_back(c);
                        ack();
                        st = CMD;
                        return;
                    }
                    case AN3155_GET_ID:
                        ack();
                        out.push_back(1);
                        out.push_back((std::uint8_t)(pid >> 8));
                        out.push_back((std::uint8_t)pid);
                        ack();
                        st = CMD;
                        return;
                    case AN3155_READ:
                    case AN3155_WRITE:
                    case AN3155_GO:
                        if (read_protected && cmd != AN3155_GO)
                            return nack();
                        ack();
                        st = ADDR;
                        need = 5;
                        acc.clear();
                        return;
                    case AN3155_EXT_ERASE:
                        ack();
                        st = ERASE_N;
                        need = 2;
                        acc.clear();
                        return;
                    default:
                        return nack();
                }
            case ADDR:
                acc.push_back(b);
                if (acc.size() < need)
                    return;
                if (xor_of(acc, 4) != acc[4])
                    return nack();
                addr = ((std::uint32_t)acc[0] << 24) | ((std::uint32_t)acc[1] << 16) |
                       ((std::uint32_t)acc[2] << 8) | acc[3];
                if (addr < BASE || addr >= BASE + SIZE)
                    return nack();
                ack();
                acc.clear();
                if (cmd == AN3155_GO) {
                    jumped = true;
                    st = RUNNING;
                } else if (cmd == AN3155_READ) {
                    st = READ_LEN;
                } else {
                    st = WRITE_LEN;
                }
                return;
            case READ_LEN:
                acc.push_back(b);
                if (acc.size() < 2)
                    return;
                if ((std::uint8_t)(acc[0] ^ acc[1]) != 0xFF)
                    return nack();
                ack();
                for (unsigned k = 0; k <= acc[0]; k++)
                    out.push_back(flash[addr - BASE + k]);
                st = CMD;
                return;
            case WRITE_LEN:
                acc.assign(1, b);
                need = (std::size_t)b + 1 + 2; // N, N+1 data bytes, checksum
                st = WRITE_DATA;
                return;
            case WRITE_DATA:
                acc.push_back(b);
                if (acc.size() < need)
                    return;
                if (xor_of(acc, need - 1) != acc[need - 1])
                    return nack();
                if (stop_after_writes >= 0 && writes >= stop_after_writes) {
                    stop_answering = true;
                    return;
                }
                for (std::size_t k = 0; k + 2 < need; k++)
                    flash[addr - BASE + k] &= acc[1 + k];
                if (bad_flash && writes == 2)
                    flash[addr - BASE + 7] = 0x5A;
                writes++;
                ack();
                st = CMD;
                return;
            case ERASE_N:
                acc.push_back(b);
                if (acc.size() < 2)
                    return;
                need = 2 + 2 * (((std::size_t)acc[0] << 8 | acc[1]) + 1) + 1;
                st = ERASE_LIST;
                return;
            case ERASE_LIST: {
                acc.push_back(b);
                if (acc.size() < need)
                    return;
                if (xor_of(acc, need - 1) != acc[need - 1])
                    return nack();
                for (std::size_t k = 2; k + 1 < need; k += 2) {
                    unsigned s = (unsigned)acc[k] << 8 | acc[k + 1];
                    if (s > 11)
                        return nack();
                    std::uint32_t a = sector_addr(s), e = sector_addr(s + 1);
                    std::memset(&flash[a - BASE], 0xFF, e - a);
                    erased.push_back(s);
                }
                erases++;
                ack();
                st = CMD;
                return;
            }
            case RUNNING:
                return; // the application runs: the bootloader is gone
        }
    }
    void write(const std::uint8_t *d, std::size_t n) override {
        for (std::size_t k = 0; k < n; k++)
            if (!stop_answering)
                byte(d[k]);
    }
    std::size_t read(std::uint8_t *buf, std::size_t cap, int) override {
        std::size_t n = 0;
        while (n < cap && !out.empty()) {
            buf[n++] = out.front();
            out.pop_front();
        }
        return n;
    }
    void flush_input() override { out.clear(); }
};

} // namespace fringe::flash
