/* Start-up of the STM32F446RE: the vector table (RM0390 10.2, table 38: the first 16 entries are
 * the Cortex-M4's own, reserved ones 0; every interrupt without a handler here spins in
 * default_handler), .data copied from flash, .bss zeroed, the FPU enabled, then main().
 * Also the two memory functions the compiler may call for struct copies (there is no libc). */
#include <stddef.h>
#include <stdint.h>

#include "registers.h"

extern uint32_t _stack_top, _data_start, _data_end, _data_load, _bss_start, _bss_end;
int main(void);
void reset_handler(void);
void systick_handler(void);
void can1_tx_handler(void);
void can1_rx0_handler(void);

static void default_handler(void) {
    for (;;) {
        /* an unexpected interrupt or a fault: spin; the independent watchdog resets the board,
         * and the amplifier enable line falls back to its pull-down (off) */
    }
}

void *memset(void *dst, int c, size_t n) {
    uint8_t *d = dst;
    while (n--) *d++ = (uint8_t)c;
    return dst;
}

void *memcpy(void *dst, const void *src, size_t n) {
    uint8_t *d = dst;
    const uint8_t *s = src;
    while (n--) *d++ = *s++;
    return dst;
}

typedef void (*vector_t)(void);

__attribute__((section(".vectors"), used)) static const vector_t vectors[16 + 21] = {
    (vector_t)(uintptr_t)&_stack_top,
    reset_handler,
    default_handler,  /* NMI */
    default_handler,  /* HardFault */
    default_handler,  /* MemManage */
    default_handler,  /* BusFault */
    default_handler,  /* UsageFault */
    0,
    0,
    0,
    0,
    default_handler,  /* SVCall */
    default_handler,
    0,
    default_handler,  /* PendSV */
    systick_handler,  /* SysTick */
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    default_handler,
    can1_tx_handler,  /* CAN1_TX (IRQ 19) */
    can1_rx0_handler,  /* CAN1_RX0 (IRQ 20) */
};

void reset_handler(void) {
    uint32_t *src = &_data_load;
    for (uint32_t *dst = &_data_start; dst < &_data_end;) *dst++ = *src++;
    for (uint32_t *dst = &_bss_start; dst < &_bss_end;) *dst++ = 0;
    SCB_CPACR |= 0xFu << 20; /* the FPU, before any float instruction */
    (void)main();
    default_handler();
}
