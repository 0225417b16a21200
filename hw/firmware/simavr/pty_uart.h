/* UART0 of the simulated AVR on a pseudo-terminal (our own openpty bridge on the UART IRQs). */
#ifndef VERGECAL_PTY_UART_H
#define VERGECAL_PTY_UART_H

#include <stddef.h>
#include <stdint.h>

#include "sim_avr.h"

typedef struct pty_uart {
	struct avr_t *avr;
	int master;              /* our end of the pty */
	int slave;               /* kept open so the pty survives a client closing it */
	char slave_name[64];     /* the path a client opens, e.g. /dev/pts/3 */
	char uart;               /* the UART name, e.g. '0' */
	int xon;                 /* the UART can take another byte */
	uint8_t in[256];         /* bytes read from the pty, not yet given to the UART */
	size_t in_head, in_len;
} pty_uart_t;

/* Open the pty (raw, no echo) and attach it to UART `uart` ('0'). Returns 0 or -1 (errno). */
int pty_uart_init(pty_uart_t *p, struct avr_t *avr, char uart);

/* Move bytes from the pty into the UART while it accepts them. Call often from the sim loop. */
void pty_uart_pump(pty_uart_t *p);

#endif
