/* Non-volatile settings (hal_nv.h) in flash sector 11 (128 KiB at 0x080E0000), outside the
 * image so reflashing keeps them. Records are appended: {magic, length, CRC-32C, data padded
 * to 4 bytes}; the last intact record wins, a torn write is skipped, and the sector is erased
 * only when full. Erase and programming run from RAM with interrupts masked while the watchdog
 * is kicked, since the CPU cannot fetch from flash during an erase.
 * QEMU maps flash read-only and has no flash interface: there the records live in a RAM area
 * that survives a software reset (same format). */
#include <string.h>

#include "fringe/crc32c.h"
#include "hal/hal.h"
#include "port/stm32f4/board.h"
#include "port/stm32f4/regs.h"

#define NV_MAGIC 0x31564E46u /* "FNV1" */
#define NV_HDR 12u
#define NV_SECTOR 11u

#ifdef FRINGE_BOARD_QEMU
#define NV_SIZE 2048u
__attribute__((section(".noinit"))) static uint32_t nv_ram[NV_SIZE / 4u];
#define NV_BASE ((uint32_t)(uintptr_t)nv_ram)
#else
#define NV_SIZE (128u * 1024u)
#define NV_BASE 0x080E0000u
#endif

static uint32_t rd32(uint32_t addr) {
    return REG32(addr);
}

static uint32_t rec_size(uint32_t len) {
    return NV_HDR + ((len + 3u) & ~3u);
}

/* Finds the last intact record and the first free offset. */
static void scan(uint32_t *last, uint32_t *free_off) {
    uint32_t off = 0;
    *last = UINT32_MAX;
    while (off + NV_HDR <= NV_SIZE) {
        uint32_t magic = rd32(NV_BASE + off);
        uint32_t len = rd32(NV_BASE + off + 4u);
        if (magic != NV_MAGIC || len > HAL_NV_MAX_BYTES || off + rec_size(len) > NV_SIZE)
            break;
        uint32_t crc = rd32(NV_BASE + off + 8u);
        if (proto_crc32c((const void *)(uintptr_t)(NV_BASE + off + NV_HDR), len) == crc)
            *last = off;
        off += rec_size(len);
    }
    *free_off = off;
}

void nv_init(void) {
#ifdef FRINGE_BOARD_QEMU
    /* Fresh power-on RAM is random: keep it only if it parses as a record chain. */
    uint32_t last, free_off;
    scan(&last, &free_off);
    if (last == UINT32_MAX)
        memset(nv_ram, 0xFF, sizeof(nv_ram));
#endif
}

hal_status_t hal_nv_read(uint8_t *buf, size_t cap, size_t *len) {
    uint32_t last, free_off;
    scan(&last, &free_off);
    if (last == UINT32_MAX) {
        *len = 0;
        return HAL_ERR_EMPTY;
    }
    uint32_t n = rd32(NV_BASE + last + 4u);
    if (n > cap)
        return HAL_ERR_IO;
    memcpy(buf, (const void *)(uintptr_t)(NV_BASE + last + NV_HDR), n);
    *len = n;
    return HAL_OK;
}

#ifdef FRINGE_BOARD_QEMU
static bool erase_all(void) {
    memset(nv_ram, 0xFF, sizeof(nv_ram));
    return true;
}
static bool program_words(uint32_t addr, const uint32_t *w, uint32_t count) {
    memcpy((void *)(uintptr_t)addr, w, 4u * count);
    return true;
}
#else
__attribute__((section(".ramfunc"), noinline)) static bool flash_wait(void) {
    while (FLASH_SR & FLASH_SR_BSY)
        IWDG_KR = IWDG_KEY_RELOAD;
    return (FLASH_SR & FLASH_SR_ERRORS) == 0;
}

__attribute__((section(".ramfunc"), noinline)) static bool ram_erase(uint32_t cr) {
    FLASH_CR = cr;
    FLASH_CR = cr | FLASH_CR_STRT;
    bool ok = flash_wait();
    FLASH_CR = 0;
    return ok;
}

__attribute__((section(".ramfunc"), noinline)) static bool
ram_program(volatile uint32_t *dst, const uint32_t *w, uint32_t count) {
    bool ok = true;
    FLASH_CR = FLASH_CR_PSIZE_X32 | FLASH_CR_PG;
    for (uint32_t k = 0; k < count && ok; k++) {
        dst[k] = w[k];
        ok = flash_wait();
    }
    FLASH_CR = 0;
    return ok;
}

static void unlock(void) {
    if (FLASH_CR & FLASH_CR_LOCK) {
        FLASH_KEYR = FLASH_KEY1;
        FLASH_KEYR = FLASH_KEY2;
    }
    FLASH_SR = FLASH_SR_ERRORS; /* clear old error flags (write 1) */
}

/* The ART caches may still hold what the sector contained before an erase or a write. */
static void flush_caches(void) {
    uint32_t acr = FLASH_ACR;
    uint32_t off = acr & ~(FLASH_ACR_DCEN | FLASH_ACR_ICEN);
    FLASH_ACR = off;
    FLASH_ACR = off | FLASH_ACR_DCRST | FLASH_ACR_ICRST;
    FLASH_ACR = off;
    FLASH_ACR = acr;
}

static bool erase_all(void) {
    hal_irq_state_t s = hal_critical_enter();
    unlock();
    bool ok = ram_erase(FLASH_CR_PSIZE_X32 | FLASH_CR_SER | (NV_SECTOR << FLASH_CR_SNB_SHIFT));
    FLASH_CR = FLASH_CR_LOCK;
    flush_caches();
    hal_critical_exit(s);
    return ok;
}

static bool program_words(uint32_t addr, const uint32_t *w, uint32_t count) {
    hal_irq_state_t s = hal_critical_enter();
    unlock();
    bool ok = ram_program((volatile uint32_t *)(uintptr_t)addr, w, count);
    FLASH_CR = FLASH_CR_LOCK;
    flush_caches();
    hal_critical_exit(s);
    return ok;
}
#endif

hal_status_t hal_nv_write(const uint8_t *buf, size_t len) {
    if (len > HAL_NV_MAX_BYTES)
        return HAL_ERR_ARG;
    uint32_t words[(NV_HDR + HAL_NV_MAX_BYTES + 3u) / 4u];
    memset(words, 0xFF, sizeof(words));
    words[0] = NV_MAGIC;
    words[1] = (uint32_t)len;
    words[2] = proto_crc32c(buf, len);
    memcpy(&words[3], buf, len);
    uint32_t size = rec_size((uint32_t)len);
    uint32_t last, off;
    scan(&last, &off);
    /* The free area must really be erased (a torn record may have left bits behind). */
    bool clean = off + size <= NV_SIZE;
    for (uint32_t a = off; clean && a < off + size; a += 4u)
        clean = rd32(NV_BASE + a) == 0xFFFFFFFFu;
    if (!clean) {
        if (!erase_all())
            return HAL_ERR_IO;
        off = 0;
    }
    if (!program_words(NV_BASE + off, words, size / 4u))
        return HAL_ERR_IO;
    if (memcmp((const void *)(uintptr_t)(NV_BASE + off), words, size) != 0)
        return HAL_ERR_IO;
    return HAL_OK;
}
