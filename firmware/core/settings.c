/*
 * Configuration: the build's defaults, the device's limits on a configuration, and the settings
 * persisted through hal_nv (magic, version, CONFIG payload, CRC-32C).
 */
#include <string.h>

#include "core/core_priv.h"
#include "fringe/crc32c.h"

#define SETTINGS_MAGIC 0x46524E47u /* "FRNG" */
#define SETTINGS_VERSION 1u
#define SETTINGS_SIZE (4u + 1u + PROTO_CONFIG_SIZE + 4u)

/* The build's defaults must run in both modes: the dead time covers the notice master mode
 * needs (PROTOCOL.md §4.13, firmware/README.md). */
static void default_config(proto_config_t *c) {
    memset(c, 0, sizeof *c);
    c->polarity = 0;
    c->min_exposure_us = 10;
    c->max_exposure_us = 1000000;
    c->settle_us = 50;
    c->dead_time_us = 50;
    if (c->dead_time_us < core_notice_us())
        c->dead_time_us = core_notice_us();
    c->strobe_window_us = 1000;
    c->link_timeout_ms = 2000;
    c->pattern_count = 256;
    c->trig_pulse_us = 10;
}

/* Device-side limits on top of proto_config_check(): every duration must be representable in
 * 32-bit ticks, and pulses must be at least one tick. */
proto_status_t core_config_apply(const proto_config_t *cfg, uint16_t *detail) {
    uint16_t off = 0;
    if (proto_config_check(cfg, &off) != PROTO_OK) {
        *detail = off;
        return PROTO_ERR_CONFIG;
    }
    const uint64_t max32 = 0xFFFFFFFFu;
    if (core_us_to_ticks(cfg->min_exposure_us) == 0) {
        *detail = PROTO_CONFIG_OFF_min_exposure_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->max_exposure_us) > max32) {
        *detail = PROTO_CONFIG_OFF_max_exposure_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->settle_us) > max32) {
        *detail = PROTO_CONFIG_OFF_settle_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->dead_time_us) > max32) {
        *detail = PROTO_CONFIG_OFF_dead_time_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->strobe_window_us) > max32) {
        *detail = PROTO_CONFIG_OFF_strobe_window_us;
        return PROTO_ERR_CONFIG;
    }
    if (core_us_to_ticks(cfg->trig_pulse_us) == 0) {
        *detail = PROTO_CONFIG_OFF_trig_pulse_us;
        return PROTO_ERR_CONFIG;
    }
    g_core.cfg = *cfg;
    hal_gpio_set_polarity(cfg->polarity);
    *detail = 0;
    return PROTO_OK;
}

void core_settings_save(void) {
    uint8_t blob[SETTINGS_SIZE];
    size_t n = 0;
    blob[0] = (uint8_t)SETTINGS_MAGIC;
    blob[1] = (uint8_t)(SETTINGS_MAGIC >> 8);
    blob[2] = (uint8_t)(SETTINGS_MAGIC >> 16);
    blob[3] = (uint8_t)(SETTINGS_MAGIC >> 24);
    blob[4] = SETTINGS_VERSION;
    if (proto_config_encode(&g_core.cfg, blob + 5, PROTO_CONFIG_SIZE, &n) != PROTO_OK ||
        n != PROTO_CONFIG_SIZE) {
        core_internal_fault((uint16_t)__LINE__);
        return;
    }
    uint32_t crc = proto_crc32c(blob, 5u + PROTO_CONFIG_SIZE);
    for (unsigned i = 0; i < 4; i++)
        blob[5u + PROTO_CONFIG_SIZE + i] = (uint8_t)(crc >> (8u * i));
    if (hal_nv_write(blob, sizeof blob) != HAL_OK)
        core_send_log(PROTO_LOG_WARN, PROTO_ERR_INTERNAL, "settings write failed", 0);
}

/* Loads the persisted configuration; falls back to the defaults (and says why) when the blob
 * is missing, damaged or inconsistent. */
void core_settings_load(void) {
    proto_config_t def;
    default_config(&def);
    uint8_t blob[HAL_NV_MAX_BYTES];
    size_t len = 0;
    uint16_t detail = 0;
    hal_status_t hs = hal_nv_read(blob, sizeof blob, &len);
    const char *why = NULL;
    proto_config_t cfg;
    if (hs == HAL_ERR_EMPTY) {
        why = NULL;
    } else if (hs != HAL_OK) {
        why = "settings unreadable, defaults used";
    } else if (len != SETTINGS_SIZE) {
        why = "settings have the wrong size, defaults used";
    } else {
        uint32_t crc = (uint32_t)blob[len - 4] | ((uint32_t)blob[len - 3] << 8) |
                       ((uint32_t)blob[len - 2] << 16) | ((uint32_t)blob[len - 1] << 24);
        uint32_t magic = (uint32_t)blob[0] | ((uint32_t)blob[1] << 8) | ((uint32_t)blob[2] << 16) |
                         ((uint32_t)blob[3] << 24);
        if (magic != SETTINGS_MAGIC || blob[4] != SETTINGS_VERSION)
            why = "settings of another format, defaults used";
        else if (crc != proto_crc32c(blob, len - 4))
            why = "settings checksum mismatch, defaults used";
        else if (proto_config_decode(blob + 5, PROTO_CONFIG_SIZE, &cfg) != PROTO_OK ||
                 core_config_apply(&cfg, &detail) != PROTO_OK)
            why = "stored settings invalid, defaults used";
    }
    if (hs == HAL_OK && why == NULL)
        return; /* applied above */
    if (core_config_apply(&def, &detail) != PROTO_OK)
        core_internal_fault((uint16_t)__LINE__);
    if (why)
        core_send_log(PROTO_LOG_WARN, PROTO_ERR_CONFIG, why, 0);
}
