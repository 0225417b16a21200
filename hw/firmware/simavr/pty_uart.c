/* UART0 <-> pty bridge: bytes the AVR sends go to the pty master at once; bytes a client writes
 * are read from the master without blocking and fed to the UART while its receive FIFO has room
 * (the UART's XON/XOFF IRQs). Output is dropped when nobody reads the pty and its buffer is full,
 * as on a real line. */
#define _GNU_SOURCE
#include "pty_uart.h"

#include <errno.h>
#include <fcntl.h>
#include <pty.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include "avr_uart.h"
#include "sim_irq.h"

static void on_output(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	pty_uart_t *p = param;
	uint8_t byte = (uint8_t)value;
	ssize_t n = write(p->master, &byte, 1);
	(void)n; /* EAGAIN: nobody is reading, the byte is lost as on a real line */
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	((pty_uart_t *)param)->xon = 1;
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	((pty_uart_t *)param)->xon = 0;
}

int pty_uart_init(pty_uart_t *p, struct avr_t *avr, char uart)
{
	memset(p, 0, sizeof(*p));
	p->avr = avr;
	p->uart = uart;
	p->xon = 1;
	struct termios raw;
	memset(&raw, 0, sizeof(raw));
	cfmakeraw(&raw);
	if (openpty(&p->master, &p->slave, p->slave_name, &raw, NULL) != 0)
		return -1;
	tcsetattr(p->slave, TCSANOW, &raw);
	fcntl(p->master, F_SETFL, fcntl(p->master, F_GETFL) | O_NONBLOCK);

	/* Lines are ours: simavr must not also print them on the console. */
	uint32_t flags = 0;
	avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS(uart), &flags);
	flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS(uart), &flags);

	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(uart), UART_IRQ_OUTPUT),
				on_output, p);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(uart), UART_IRQ_OUT_XON),
				on_xon, p);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(uart), UART_IRQ_OUT_XOFF),
				on_xoff, p);
	return 0;
}

void pty_uart_pump(pty_uart_t *p)
{
	if (p->in_len == 0) {
		ssize_t n = read(p->master, p->in, sizeof(p->in));
		if (n <= 0)
			return; /* EAGAIN, or EIO while no client has the pty open */
		p->in_head = 0;
		p->in_len = (size_t)n;
	}
	avr_irq_t *input = avr_io_getirq(p->avr, AVR_IOCTL_UART_GETIRQ(p->uart), UART_IRQ_INPUT);
	while (p->in_len > 0 && p->xon) {
		avr_raise_irq(input, p->in[p->in_head]);
		p->in_head++;
		p->in_len--;
	}
}
