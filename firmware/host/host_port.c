/* host/host_port.c: host build of the link: fake EEPROM, UART, control. */
/*
 * Built with frame.c, link.c, store.c, table.c and active.c into
 * liblinkhost.so (tests/test_link_host.py drives it with ctypes) and into
 * the libFuzzer target (fuzz/fuzz_link.c). The EEPROM can be told to lose
 * power after N more byte writes: that write leaves a random byte and the
 * board is dead until hl_power_on().
 */
#include <stdint.h>
#include <string.h>

#include "../active.h"
#include "../control.h"
#include "../link.h"
#include "../link_proto.h"
#include "../port.h"

#define EE_SIZE 4096
#define QUEUE 65536

static uint8_t eeprom[EE_SIZE];
static long fail_after = -1;      /* writes left before the power cut */
static int dead;
static unsigned long writes, rng = 12345;

static uint8_t rxq[QUEUE], txq[QUEUE];
static unsigned rx_head, rx_tail, tx_len;

static uint8_t state = HBT_STATE_IDLE;
static uint16_t landed;

/* The C equivalent that avr-libc documents for _crc_xmodem_update. */
uint16_t _crc_xmodem_update(uint16_t crc, uint8_t data)
{
    crc = crc ^ ((uint16_t)data << 8);
    for (int i = 0; i < 8; i++) {
        if (crc & 0x8000)
            crc = (uint16_t)((crc << 1) ^ 0x1021);
        else
            crc = (uint16_t)(crc << 1);
    }
    return crc;
}

uint8_t port_ee_read(uint16_t a)
{
    return a < EE_SIZE ? eeprom[a] : 0xFF;
}

void port_ee_read_block(uint8_t *dst, uint16_t a, uint16_t n)
{
    for (uint16_t i = 0; i < n; i++)
        dst[i] = port_ee_read((uint16_t)(a + i));
}

/* Writes complete at once here: a save runs to its end within the
 * link_poll that starts it (unless the power is cut). */
uint8_t port_ee_ready(void)
{
    return !dead;
}

void port_ee_write_start(uint16_t a, uint8_t v)
{
    if (dead || a >= EE_SIZE)
        return;
    if (fail_after == 0) {
        rng = rng * 6364136223846793005UL + 1442695040888963407UL;
        eeprom[a] = (uint8_t)(rng >> 33);
        dead = 1;
        return;
    }
    if (fail_after > 0)
        fail_after--;
    eeprom[a] = v;
    writes++;
}

void port_service(void)
{
}

uint8_t port_rx(uint8_t *b)
{
    if (dead || rx_tail == rx_head)
        return 0;
    *b = rxq[rx_tail++ % QUEUE];
    return 1;
}

void port_tx(uint8_t b)
{
    if (!dead && tx_len < QUEUE)
        txq[tx_len++] = b;
}

uint16_t link_rx_errors(void)
{
    return 0;
}

/* The control loop as the link sees it (the real one runs in simavr). */
uint8_t control_state(void)
{
    return state;
}

uint16_t control_hops_landed(void)
{
    return landed;
}

uint8_t control_fault(void)
{
    return 0;
}

void control_stop(void)
{
    state = LINK_STATE_STOPPED;
}

uint8_t control_start(uint16_t n)
{
    (void)n;
    if (state != LINK_STATE_STOPPED && state != HBT_STATE_DONE)
        return 0;
    state = HBT_STATE_IDLE;
    landed = 0;
    return 1;
}

void control_reload(void)
{
}

/* ---- API for ctypes and the fuzzer ---- */

uint8_t *hl_eeprom(void)
{
    return eeprom;
}

/* Boot: returns active_boot()'s enum table_status. */
int hl_power_on(void)
{
    dead = 0;
    fail_after = -1;
    rx_head = rx_tail = tx_len = 0;
    state = HBT_STATE_IDLE;
    landed = 0;
    link_init();
    return active_boot();
}

void hl_fail_after(long n, unsigned long seed)
{
    fail_after = n;
    rng = seed;
}

int hl_dead(void)
{
    return dead;
}

unsigned long hl_writes(void)
{
    return writes;
}

/* n frame periods pass without a byte. */
void hl_tick(unsigned n)
{
    while (n--)
        link_tick();
}

void hl_feed(const uint8_t *p, unsigned n)
{
    for (unsigned i = 0; i < n; i++)
        rxq[rx_head++ % QUEUE] = p[i];
    link_poll();
}

unsigned hl_take_tx(uint8_t *p, unsigned max)
{
    unsigned n = tx_len < max ? tx_len : max;

    memcpy(p, txq, n);
    memmove(txq, txq + n, tx_len - n);
    tx_len -= n;
    return n;
}

/* The active table: copies it to p, returns its length; *src = LINK_SRC. */
unsigned hl_active(uint8_t *p, unsigned max, int *src)
{
    unsigned n = active.len < max ? active.len : max;

    for (unsigned i = 0; i < n; i++)
        p[i] = active_u8((uint16_t)i);
    *src = active.src;
    return n;
}

static const uint8_t *vbuf;
static unsigned vlen;

static uint8_t vreader(uint16_t off)
{
    return off < vlen ? vbuf[off] : 0;
}

int hl_validate(const uint8_t *p, unsigned n, int strict)
{
    vbuf = p;
    vlen = n;
    return table_validate(vreader, HBT_CAPACITY, strict ? TABLE_STRICT : 0);
}
