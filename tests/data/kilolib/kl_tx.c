/* Test program on kilolib (this project's, not kilolib's): sends MESSAGES in order, one per
 * kilolib transmit slot, then stops. Built by make-captures.sh against a kilolib checkout. */
#include "kilolib.h"
#include "message_crc.h"

/* data[9], type: see messages.txt (the same list, one per line). */
#include "messages.h"

static message_t msg;
static uint8_t next;

static void setup(void) { next = 0; }
static void loop(void) {}

static message_t *tx(void) {
    if (next >= MESSAGE_COUNT) return 0;
    for (uint8_t i = 0; i < 9; i++) msg.data[i] = MESSAGES[next][i];
    msg.type = MESSAGES[next][9];
    msg.crc = message_crc(&msg);
    return &msg;
}

static void tx_success(void) { next++; }

int main(void) {
    kilo_init();
    kilo_message_tx = tx;
    kilo_message_tx_success = tx_success;
    kilo_start(setup, loop);
    return 0;
}
