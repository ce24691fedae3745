// STM32 ROM bootloader over a UART (ST AN3155): 0x7F sync, GET, GET ID, READ MEMORY,
// WRITE MEMORY, EXTENDED ERASE, GO; every command is a byte and its complement, answered with
// ACK 0x79 or NACK 0x1F; addresses and data carry an XOR checksum. The byte link is an
// interface so the protocol is tested against a simulated bootloader.
#pragma once

#include "flash/image.hpp"

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace fringe::flash {

class ByteLink {
  public:
    virtual ~ByteLink() = default;
    // Throws Error when the link fails (device gone).
    virtual void write(const std::uint8_t *data, std::size_t len) = 0;
    // Reads up to `cap` bytes, waiting at most timeout_ms; returns 0 on timeout.
    virtual std::size_t read(std::uint8_t *buf, std::size_t cap, int timeout_ms) = 0;
    // Drops unread input.
    virtual void flush_input() = 0;
};

enum : std::uint8_t {
    AN3155_ACK = 0x79,
    AN3155_NACK = 0x1F,
    AN3155_SYNC = 0x7F,
    AN3155_GET = 0x00,
    AN3155_GET_ID = 0x02,
    AN3155_READ = 0x11,
    AN3155_GO = 0x21,
    AN3155_WRITE = 0x31,
    AN3155_EXT_ERASE = 0x44,
};
constexpr std::uint16_t STM32F405_407_PID = 0x0413;

class UartBootloader {
  public:
    explicit UartBootloader(ByteLink &link, int timeout_ms = 1000) : l_(link), to_(timeout_ms) {}
    void sync(int attempts = 5);
    // Bootloader version and the commands it supports.
    std::vector<std::uint8_t> get(std::uint8_t *version = nullptr);
    std::uint16_t get_id();
    void read_memory(std::uint32_t addr, std::uint8_t *out, std::size_t n);         // n 1..256
    void write_memory(std::uint32_t addr, const std::uint8_t *data, std::size_t n); // n 1..256
    void extended_erase(const std::vector<unsigned> &sectors, int timeout_ms);
    void go(std::uint32_t addr);

  private:
    void send_cmd(std::uint8_t cmd, const char *what);
    void expect_ack(const char *what, int timeout_ms = -1);
    std::uint8_t read_byte(const char *what, int timeout_ms = -1);
    void send_address(std::uint32_t addr, const char *what);
    ByteLink &l_;
    int to_;
};

// Whole update over the UART bootloader: sync, chip check (GET ID), erase of the needed
// sectors, write, read-back verify, GO. Throws Error; returns only after the read-back matched.
void program_uart(ByteLink &link, const FirmwareImage &img, Progress progress = nullptr,
                  void *ctx = nullptr, bool go = true);

// A serial port set up for the bootloader: raw 8E1 (even parity, as AN3155 requires).
std::unique_ptr<ByteLink> open_serial_bootloader(const std::string &device, int baud);

} // namespace fringe::flash
