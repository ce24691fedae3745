/*
 * Link, receive side: received bytes -> frame decoder -> command handler. Receive errors are
 * answered with an unsolicited ERROR naming the problem (and the frame's seq when its CRC was
 * good); the decoder resynchronises on the next delimiter and never delivers a payload over
 * PROTO_MAX_PAYLOAD.
 */
#include "core/core_priv.h"

void core_receive_init(void) {
    proto_decoder_init(&g_core.dec, g_core.dec_buf, sizeof g_core.dec_buf);
}

void core_receive_poll(void) {
    uint8_t chunk[64];
    size_t n;
    /* Bounded per call so that one flood of bytes cannot starve the sequencer. */
    unsigned rounds = 16;
    while (rounds-- && (n = core_rxq_pop(&g_core.rxq, chunk, sizeof chunk)) > 0) {
        g_core.last_rx = hal_clock_now();
        g_core.link_seen = true;
        for (size_t i = 0; i < n; i++) {
            proto_rx_t rx = proto_decoder_push(&g_core.dec, chunk[i]);
            if (rx == PROTO_RX_NONE)
                continue;
            if (rx == PROTO_RX_FRAME) {
                core_cmd_handle(proto_decoder_header(&g_core.dec),
                                proto_decoder_payload(&g_core.dec));
            } else if (proto_decoder_header_valid(&g_core.dec)) {
                /* CRC good: the header names the frame (VERSION: detail = its version). */
                const proto_header_t *h = proto_decoder_header(&g_core.dec);
                core_send_error(proto_rx_status(rx), rx == PROTO_RX_VERSION ? h->version : 0u,
                                h->seq, h->type);
            } else {
                core_send_error(proto_rx_status(rx), 0, 0xFFFFu, 0);
            }
        }
    }
    unsigned dropped = atomic_load_explicit(&g_core.rxq.dropped, memory_order_relaxed);
    if (dropped) {
        atomic_fetch_sub_explicit(&g_core.rxq.dropped, dropped, memory_order_relaxed);
        core_send_log(PROTO_LOG_ERROR, PROTO_ERR_OVERRUN, "receive queue overflow, bytes lost",
                      dropped);
    }
}
