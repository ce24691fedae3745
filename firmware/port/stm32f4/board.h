/* Internal interface of the STM32F4 board port: the pieces (clock, timers, GPIO, USART, USB,
 * settings) and the build-time choices a variant (the QEMU build) overrides. Not for the core. */
#ifndef FRINGE_STM32F4_BOARD_H
#define FRINGE_STM32F4_BOARD_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* ---- build variant ----------------------------------------------------------------------------
 * FRINGE_BOARD_QEMU: netduinoplus2 under qemu-system-arm, where RCC, GPIO, flash interface, IWDG
 * and OTG_FS read as zero and the timers have no capture/compare hardware. */
#ifdef FRINGE_BOARD_QEMU
#define BOARD_HAS_ROM_BOOTLOADER 0
#define BOARD_HAS_USB 0
#define BOARD_NAME "qemu-netduino2"
/* QEMU 7.2 has no compare/capture or reliable timer interrupt: the loop polls instead. */
#define BOARD_CAN_SLEEP 0
/* QEMU's stm32f2xx_timer counts at 1 GHz of virtual time before the prescaler. */
#define BOARD_TIMER_CLOCK_HZ(clk) 1000000000u
#else
#define BOARD_HAS_ROM_BOOTLOADER 1
#define BOARD_HAS_USB 1
#define BOARD_NAME "stm32f4"
#define BOARD_CAN_SLEEP 1
#define BOARD_TIMER_CLOCK_HZ(clk) ((clk).apb1_timer_hz)
#endif

#define FRINGE_USB_VID 0x1209u
#define FRINGE_USB_PID 0xF51Fu
#ifndef FRINGE_BUILD_ID
#define FRINGE_BUILD_ID 0u
#endif

#define BOARD_BOOT_REQUEST_MAGIC 0xB007100Du
/* Timebase tick rate (hal_clock_hz). */
#define BOARD_TICK_HZ 1000000u
/* SysTick rate: wakes the main loop so core_task() runs (and kicks the watchdog) when idle. */
#define BOARD_SYSTICK_HZ 100u
/* Interrupt priority of every interrupt that calls a core upcall (one producer level). */
#define BOARD_IRQ_PRIORITY 0x80u
#define BOARD_USART_BAUD 115200u

extern volatile uint32_t board_boot_request;
extern volatile uint32_t board_reset_flags;

/* startup.c / main.c */
__attribute__((noreturn)) void board_main(void);
__attribute__((noreturn)) void board_fault(void);
/* Set by every interrupt that posted to the core, cleared by the main loop (sleep guard). */
extern volatile uint32_t board_events_posted;

/* clock.c */
typedef struct {
    uint32_t sysclk_hz;
    uint32_t apb1_timer_hz; /* clock of TIM2..TIM5 */
    uint32_t apb2_hz;       /* clock of USART1 */
    bool hse_ok;            /* false: HSE or the PLL failed, running on the internal HSI */
    bool pll_ok;
} board_clock_t;
/** Brings up HSE -> PLL -> 168 MHz, with a timeout on every ready flag; falls back to HSI. */
void clock_init(board_clock_t *out);
extern board_clock_t board_clock;

/* timer.c: timebase TIM5 (32-bit, CH1/CH2 capture, CH3 CAM_TRIG, CH4 alarm), TIM2 (CH2 PROJ_TRIG,
 * CH3 PAT_LATCH) counting in lockstep. */
void timer_init(uint32_t timer_clock_hz);
/* Output polarity of a timer-driven line (CCxP). */
void timer_apply_polarity(int line, bool active_low);
/* Direct level on a timer-driven output; false (nothing done) while a pulse owns the line. */
bool timer_force(int line, bool asserted);
/* True between the start and the end of a pulse. */
bool timer_pulse_active(int line);
/* Cancels every pulse (outputs inactive) and disables both captures. */
void timer_all_idle(void);
extern volatile uint32_t timer_late_releases;
extern volatile uint32_t timer_capture_overruns;

/* gpio.c */
void gpio_init(void);
/* Active-low mask of hal_gpio_set_polarity() (bit per hal_line_t). */
extern volatile uint32_t board_active_low;
/** Electrical level an output line drives when released (pin map "idle level"). */
bool gpio_idle_level(unsigned line);

/* usart.c: USART1 on PB6 (TX) / PB7 (RX), 8N1. */
void usart_init(uint32_t pclk_hz, uint32_t baud);
size_t usart_write(const uint8_t *data, size_t len);
/** Blocking write for the fault path. */
void usart_flush(void);
/** Moves queued bytes to the USART; the main loop calls it (QEMU has no TXE interrupt). */
void usart_poll(void);
extern volatile uint32_t usart_rx_errors;

/* usb_otg.c: OTG_FS device on PA11/PA12 feeding the USB core. */
void usb_port_init(void);
bool usb_port_configured(void);
size_t usb_port_write(const uint8_t *data, size_t len);
void usb_port_flush(void);

/* transport.c: chooses the link (USB when configured and used, else the USART). */
void transport_on_rx(int link, const uint8_t *data, size_t len);
void transport_on_link_down(int link);
void transport_on_tx_ready(int link);
#define BOARD_LINK_USART 0
#define BOARD_LINK_USB 1
int transport_active_link(void);

/* timer.c: work the main loop does on every pass (QEMU: alarm and pulse bookkeeping). */
void board_idle_poll(void);

/* system.c */
void system_read_reset_cause(void);

/* nv.c */
void nv_init(void);

/* Unique id (96 bits). */
void board_uid(uint32_t out[3]);

#endif
