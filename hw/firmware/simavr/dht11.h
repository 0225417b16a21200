/* A DHT11 on one AVR pin: answers the host's start signal with its 40-bit frame. */
#ifndef VERGECAL_DHT11_H
#define VERGECAL_DHT11_H

#include <stdint.h>

#include "sim_avr.h"

typedef struct dht11 {
	struct avr_t *avr;
	char port;              /* 'B' */
	uint8_t pin;            /* bit in the port */
	int present;            /* 0: nobody answers (the controller reads nan) */
	int air_c, rh_pct;      /* what it reports */
	int host_low;           /* the AVR is pulling the line low */
	uint64_t low_since;     /* cycle the AVR started pulling low */
	int segment;            /* index into the answer being sent, -1 when idle */
	uint8_t frame[5];
} dht11_t;

/* Attach to `port`/`pin` (the line idles high through its pull-up) and watch its direction. */
void dht11_init(dht11_t *d, struct avr_t *avr, char port, uint8_t pin);

#endif
