/* Test program on kilolib (this project's, not kilolib's): records every message kilolib's
 * receiver hands to the program (CRC checked by kilolib; system messages, type >= 0x80, it
 * handles itself and never passes on), in order, in SRAM for the simulator to read.
 * Built by make-captures.sh against a kilolib checkout. */
#include "kilolib.h"

#define RX_LOG_LEN 32

/* Each entry: data[9], type, crc low, crc high (the frame's bytes as sent). */
volatile uint8_t rx_log[RX_LOG_LEN][12];
/* Messages received (saturating at 255), logged or not. */
volatile uint8_t rx_count;

static void setup(void) {}
static void loop(void) {}

static void rx(message_t *m, distance_measurement_t *d) {
    (void)d;
    if (rx_count < RX_LOG_LEN) {
        volatile uint8_t *e = rx_log[rx_count];
        for (uint8_t i = 0; i < 9; i++) e[i] = m->data[i];
        e[9] = m->type;
        e[10] = (uint8_t)(m->crc & 0xFF);
        e[11] = (uint8_t)(m->crc >> 8);
    }
    if (rx_count < 255) rx_count++;
}

int main(void) {
    kilo_init();
    kilo_message_rx = rx;
    kilo_start(setup, loop);
    return 0;
}
