/* DHT11 emulation: when the AVR has pulled the data line low for at least 18 ms and releases it,
 * answer as the sensor does: 20 us high, 80 us low, 80 us high, then per bit 50 us low and
 * 26 us (0) or 70 us (1) high, most significant bit first, then 50 us low and release. The five
 * bytes are humidity, 0, temperature, 0, checksum. Levels are put on the pin with its IRQ; the
 * line is high (pull-up) whenever neither side drives it low. */
#include "dht11.h"

#include <string.h>

#include "avr_ioport.h"
#include "sim_cycle_timers.h"
#include "sim_time.h"

enum { START_LOW_US = 18000, SEGMENTS = 3 + 2 * 40 + 1 };

static void set_line(dht11_t *d, int level)
{
	avr_raise_irq(avr_io_getirq(d->avr, AVR_IOCTL_IOPORT_GETIRQ(d->port), d->pin), level);
}

/* Level and duration (us) of answer segment i. */
static void segment(const dht11_t *d, int i, int *level, uint32_t *us)
{
	if (i == 0) { *level = 1; *us = 20; return; }
	if (i == 1) { *level = 0; *us = 80; return; }
	if (i == 2) { *level = 1; *us = 80; return; }
	if (i == SEGMENTS - 1) { *level = 0; *us = 50; return; }
	int bit = (i - 3) / 2;
	if ((i - 3) % 2 == 0) { *level = 0; *us = 50; return; }
	int one = (d->frame[bit / 8] >> (7 - bit % 8)) & 1;
	*level = 1;
	*us = one ? 70 : 26;
}

static avr_cycle_count_t next_segment(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
	dht11_t *d = param;
	if (d->segment >= SEGMENTS) {
		set_line(d, 1);
		d->segment = -1;
		return 0;
	}
	int level;
	uint32_t us;
	segment(d, d->segment, &level, &us);
	set_line(d, level);
	d->segment++;
	return when + avr_usec_to_cycles(avr, us);
}

static void on_direction(struct avr_irq_t *irq, uint32_t ddr, void *param);

void dht11_init(dht11_t *d, struct avr_t *avr, char port, uint8_t pin)
{
	memset(d, 0, sizeof(*d));
	d->avr = avr;
	d->port = port;
	d->pin = pin;
	d->present = 1;
	d->air_c = 22;
	d->rh_pct = 45;
	d->segment = -1;
	set_line(d, 1);
	avr_irq_register_notify(
		avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), IOPORT_IRQ_DIRECTION_ALL),
		on_direction, d);
}


/* The AVR changed the direction of the port: output on our pin starts the host's low pulse
 * (the sketch writes LOW right after), input releases the line. */
static void on_direction(struct avr_irq_t *irq, uint32_t ddr, void *param)
{
	(void)irq;
	dht11_t *d = param;
	int output = (ddr >> d->pin) & 1;
	if (output && !d->host_low) {
		d->host_low = 1;
		d->low_since = d->avr->cycle;
		avr_cycle_timer_cancel(d->avr, next_segment, d);
		d->segment = -1;
		set_line(d, 1);
	} else if (!output && d->host_low) {
		d->host_low = 0;
		uint64_t low_us = avr_cycles_to_usec(d->avr, d->avr->cycle - d->low_since);
		if (!d->present || low_us < START_LOW_US)
			return;
		d->frame[0] = (uint8_t)d->rh_pct;
		d->frame[1] = 0;
		d->frame[2] = (uint8_t)(d->air_c < 0 ? -d->air_c : d->air_c);
		d->frame[3] = d->air_c < 0 ? 0x80 : 0;
		d->frame[4] = (uint8_t)(d->frame[0] + d->frame[1] + d->frame[2] + d->frame[3]);
		d->segment = 0;
		avr_cycle_timer_register(d->avr, 1, next_segment, d);
	}
}
