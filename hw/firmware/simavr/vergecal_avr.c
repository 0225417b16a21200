/* vergecal-avr: the rig controller's firmware (the ELF built by arduino-mk) on simavr.
 *
 *   vergecal-avr [--speed X] FIRMWARE.elf
 *
 * Simulates an ATmega328P at 16 MHz in real time (throttled to the wall clock, X times faster
 * with --speed), with UART0 on a pseudo-terminal whose path is the first line of stdout.
 * Commands on stdin, one per line, each answered with "ok ..." or "error ..." on stdout:
 *
 *   adc CH VOLTS     set analog input CH (0..7) to VOLTS (A0-A2 LM35 at 10 mV/C, A3 supply/16)
 *   dht C RH         the DHT11 on D8 reports C degrees and RH percent
 *   dht off          the DHT11 does not answer (the controller reads nan)
 *   reset            reset the AVR (as a Nano's auto-reset when a port is opened)
 *   pulses           print "pulses L <n> R <n>": signed STEP pulses so far (+ = DIR high)
 *   quit             exit (so does end of input)
 *
 * Unprompted lines: "power_off 0|1" when the power-off line (D9) changes.
 * Defaults: A0 0.35 V (35 C), A1 0.30 V, A2 0.25 V, A3 0.75 V (12 V), DHT11 22 C 45 %.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_extint.h"
#include "avr_ioport.h"
#include "sim_avr.h"
#include "sim_elf.h"

#include "dht11.h"
#include "pty_uart.h"

#define FREQUENCY 16000000
#define ADC_CHANNELS 8

/* Rig pins (hw/firmware/vergecal_rig/pins.h): STEP D2/D5, DIR D3/D6, DHT11 D8, power-off D9. */
static const uint8_t STEP_PIN[2] = {2, 5};
static const uint8_t DIR_PIN[2] = {3, 6};
#define DHT_PORT 'B'
#define DHT_PIN 0
#define POWER_OFF_PORT 'B'
#define POWER_OFF_PIN 1

typedef struct rig {
	avr_t *avr;
	pty_uart_t uart;
	dht11_t dht;
	uint32_t adc_mv[ADC_CHANNELS];
	long pulses[2];
	int step_level[2];
	int power_off;
} rig_t;

/* simavr's messages go to stderr (stdout carries the pty path and the command replies), and
 * only warnings and errors. */
static void log_to_stderr(struct avr_t *avr, const int level, const char *format, va_list ap)
{
	(void)avr;
	if (level <= LOG_WARNING)
		vfprintf(stderr, format, ap);
}

static uint64_t now_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

static void apply_adc(rig_t *rig)
{
	for (int ch = 0; ch < ADC_CHANNELS; ch++)
		avr_raise_irq(avr_io_getirq(rig->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + ch),
			      rig->adc_mv[ch]);
}

static void on_step(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	rig_t *rig = param;
	int axis = -1;
	for (int a = 0; a < 2; a++)
		if (irq == avr_io_getirq(rig->avr, AVR_IOCTL_IOPORT_GETIRQ('D'), STEP_PIN[a]))
			axis = a;
	if (axis < 0)
		return;
	if (value && !rig->step_level[axis]) {
		avr_ioport_state_t d;
		avr_ioctl(rig->avr, AVR_IOCTL_IOPORT_GETSTATE('D'), &d);
		rig->pulses[axis] += ((d.port >> DIR_PIN[axis]) & 1) ? 1 : -1;
	}
	rig->step_level[axis] = value != 0;
}

static void on_power_off(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	rig_t *rig = param;
	int level = value != 0;
	if (level != rig->power_off) {
		rig->power_off = level;
		printf("power_off %d\n", level);
		fflush(stdout);
	}
}

/* One stdin command; returns 0 to quit. */
static int command(rig_t *rig, char *line)
{
	int ch;
	double volts, air, rh;
	char word[16];
	if (sscanf(line, "adc %d %lf", &ch, &volts) == 2) {
		if (ch < 0 || ch >= ADC_CHANNELS || volts < 0 || volts > 5.0) {
			printf("error adc: channel 0..7, 0..5 V\n");
		} else {
			rig->adc_mv[ch] = (uint32_t)(volts * 1000.0 + 0.5);
			apply_adc(rig);
			printf("ok adc %d %u\n", ch, rig->adc_mv[ch]);
		}
	} else if (sscanf(line, "dht %15s", word) == 1 && strcmp(word, "off") == 0) {
		rig->dht.present = 0;
		printf("ok dht off\n");
	} else if (sscanf(line, "dht %lf %lf", &air, &rh) == 2) {
		rig->dht.present = 1;
		rig->dht.air_c = (int)(air < 0 ? air - 0.5 : air + 0.5);
		rig->dht.rh_pct = (int)(rh + 0.5);
		printf("ok dht %d %d\n", rig->dht.air_c, rig->dht.rh_pct);
	} else if (strncmp(line, "reset", 5) == 0) {
		avr_reset(rig->avr);
		apply_adc(rig);
		/* Every pin is an input after a reset: the power-off line falls back to low. */
		rig->step_level[0] = rig->step_level[1] = 0;
		if (rig->power_off) {
			rig->power_off = 0;
			printf("power_off 0\n");
		}
		printf("ok reset\n");
	} else if (strncmp(line, "pulses", 6) == 0) {
		printf("pulses L %ld R %ld\n", rig->pulses[0], rig->pulses[1]);
	} else if (strncmp(line, "quit", 4) == 0) {
		return 0;
	} else if (line[0] != '\0') {
		printf("error unknown command: %s\n", line);
	}
	fflush(stdout);
	return 1;
}

/* Read what stdin has (non-blocking) and run its complete lines; returns 0 to quit. */
static int pump_stdin(rig_t *rig)
{
	static char buf[512];
	static size_t len;
	struct pollfd pfd = {.fd = STDIN_FILENO, .events = POLLIN};
	if (poll(&pfd, 1, 0) <= 0)
		return 1;
	ssize_t n = read(STDIN_FILENO, buf + len, sizeof(buf) - 1 - len);
	if (n <= 0)
		return 0; /* end of input */
	len += (size_t)n;
	char *start = buf;
	char *nl;
	while ((nl = memchr(start, '\n', len - (size_t)(start - buf))) != NULL) {
		*nl = '\0';
		if (!command(rig, start))
			return 0;
		start = nl + 1;
	}
	len -= (size_t)(start - buf);
	memmove(buf, start, len);
	if (len == sizeof(buf) - 1)
		len = 0; /* an absurd line: drop it */
	return 1;
}

int main(int argc, char **argv)
{
	double speed = 1.0;
	const char *elf = NULL;
	for (int i = 1; i < argc; i++) {
		if (strcmp(argv[i], "--speed") == 0 && i + 1 < argc)
			speed = atof(argv[++i]);
		else if (argv[i][0] != '-')
			elf = argv[i];
	}
	if (elf == NULL || speed <= 0) {
		fprintf(stderr, "usage: vergecal-avr [--speed X] FIRMWARE.elf\n");
		return 2;
	}
	avr_global_logger_set(log_to_stderr);
	elf_firmware_t firmware;
	memset(&firmware, 0, sizeof(firmware));
	if (elf_read_firmware(elf, &firmware) != 0) {
		fprintf(stderr, "vergecal-avr: cannot read %s\n", elf);
		return 2;
	}
	static rig_t rig;
	rig.avr = avr_make_mcu_by_name("atmega328p");
	if (rig.avr == NULL || avr_init(rig.avr) != 0) {
		fprintf(stderr, "vergecal-avr: simavr has no atmega328p\n");
		return 2;
	}
	avr_load_firmware(rig.avr, &firmware);
	rig.avr->frequency = FREQUENCY;
	rig.avr->vcc = rig.avr->avcc = rig.avr->aref = 5000;
	rig.avr->log = 0;

	/* INT0/INT1 sit on D2/D3 (STEP and DIR of the left axis), low most of the time, and their
	 * default mode is "low level": strict level emulation would poll them every few cycles and
	 * halve the simulation speed. The firmware uses no external interrupt. */
	avr_extint_set_strict_lvl_trig(rig.avr, 0, 0);
	avr_extint_set_strict_lvl_trig(rig.avr, 1, 0);

	if (pty_uart_init(&rig.uart, rig.avr, '0') != 0) {
		fprintf(stderr, "vergecal-avr: openpty: %s\n", strerror(errno));
		return 2;
	}
	dht11_init(&rig.dht, rig.avr, DHT_PORT, DHT_PIN);
	for (int a = 0; a < 2; a++)
		avr_irq_register_notify(avr_io_getirq(rig.avr, AVR_IOCTL_IOPORT_GETIRQ('D'),
						      STEP_PIN[a]),
					on_step, &rig);
	avr_irq_register_notify(
		avr_io_getirq(rig.avr, AVR_IOCTL_IOPORT_GETIRQ(POWER_OFF_PORT), POWER_OFF_PIN),
		on_power_off, &rig);
	const uint32_t defaults_mv[ADC_CHANNELS] = {350, 300, 250, 750, 0, 0, 0, 0};
	memcpy(rig.adc_mv, defaults_mv, sizeof(defaults_mv));
	apply_adc(&rig);

	printf("%s\n", rig.uart.slave_name);
	fflush(stdout);

	/* Run in slices of about 0.5 ms of AVR time; after each, serve the pty and stdin, and
	 * sleep while the AVR is ahead of the wall clock. */
	const avr_cycle_count_t slice = FREQUENCY / 2000;
	uint64_t start_ns = now_ns();
	avr_cycle_count_t start_cycle = rig.avr->cycle;
	uint64_t behind_ms = 0; /* wall time the AVR could not keep up with, in total */
	for (;;) {
		avr_cycle_count_t until = rig.avr->cycle + slice;
		while (rig.avr->cycle < until) {
			int state = avr_run(rig.avr);
			if (state == cpu_Done || state == cpu_Crashed) {
				fprintf(stderr, "vergecal-avr: the AVR stopped (state %d)\n", state);
				return 1;
			}
		}
		pty_uart_pump(&rig.uart);
		if (!pump_stdin(&rig))
			break;
		if (rig.avr->cycle < start_cycle) { /* reset: restart the time base */
			start_ns = now_ns();
			start_cycle = rig.avr->cycle;
		}
		uint64_t avr_ns = (uint64_t)((double)(rig.avr->cycle - start_cycle) * 1e9 /
					     FREQUENCY / speed);
		uint64_t wall_ns = now_ns() - start_ns;
		if (avr_ns > wall_ns + 200000) {
			struct timespec ts = {0, (long)(avr_ns - wall_ns)};
			nanosleep(&ts, NULL);
		} else if (wall_ns > avr_ns + 20000000) {
			/* More than 20 ms behind (a loaded host): drop the lost time rather than
			 * run faster than real time to catch up, which would trip the watchdog. */
			start_ns += wall_ns - avr_ns;
			behind_ms += (wall_ns - avr_ns) / 1000000;
		}
	}
	if (behind_ms > 0)
		fprintf(stderr, "vergecal-avr: ran %llu ms behind real time in total\n",
			(unsigned long long)behind_ms);
	return 0;
}
