# The rig controller firmware: build the sketch for the Nano, test its core on the host, run it
# under simavr. See docs/firmware.md.
#
#   make            build the sketch with arduino-mk (build-nano/vergecal_rig.elf), print its size
#   make test       build and run the host test, build the sketch and the simavr runner
#   make simavr     build the simavr runner (build-sim/vergecal-avr)
#   make upload     flash a real Nano on MONITOR_PORT (default /dev/ttyUSB0)
#   make clean
#   PULSES_PER_STEP=N STEP_PERIOD_US=US (on any of them): driver pulses per logical step and the
#   time of one logical step (defaults in vergecal_rig/config.h: 16 and 100000). Run `make clean`
#   after changing them.
#
# Needs the Debian packages of scripts/system-deps.sh (arduino-mk, arduino-core-avr, gcc-avr,
# avr-libc, simavr, libsimavr-dev, libelf-dev, pkg-config, g++).

CXX      ?= g++
CC       ?= gcc
HOST_CXXFLAGS := -std=c++17 -Wall -Wextra -Werror -O1 -g
ifdef PULSES_PER_STEP
HOST_CXXFLAGS += -DVC_PULSES_PER_STEP=$(PULSES_PER_STEP)
endif
ifdef STEP_PERIOD_US
HOST_CXXFLAGS += -DVC_STEP_PERIOD_US=$(STEP_PERIOD_US)UL
endif
SIM_CFLAGS    := -std=gnu11 -Wall -Wextra -Werror -O2

CORE_SRCS := $(wildcard vergecal_rig/*.cpp)
CORE_HDRS := $(wildcard vergecal_rig/*.h)
ELF       := build-nano/vergecal_rig.elf
HOST_TEST := build-host/vectors_test
SIM       := build-sim/vergecal-avr
VECTORS   := ../protocol/vectors.txt

.PHONY: all sketch size test host-test simavr upload clean tools-avr tools-sim \
        reset do_upload do_eeprom error_on_caterina

all: sketch size

tools-avr:
	@for tool in avr-gcc avr-g++ avr-size; do command -v $$tool >/dev/null || { \
	  echo "firmware: $$tool is missing: install gcc-avr avr-libc arduino-mk arduino-core-avr" \
	       "(bash scripts/system-deps.sh)" >&2; exit 1; }; done
	@test -f /usr/share/arduino/Arduino.mk || { echo "firmware: /usr/share/arduino/Arduino.mk is" \
	  "missing: install arduino-mk arduino-core-avr (bash scripts/system-deps.sh)" >&2; exit 1; }

tools-sim:
	@pkg-config --exists simavr || { echo "firmware: libsimavr is missing: install simavr" \
	  "libsimavr-dev libelf-dev pkg-config (bash scripts/system-deps.sh)" >&2; exit 1; }

sketch: tools-avr
	$(MAKE) -f sketch.mk

size: sketch
	avr-size --mcu=atmega328p -C --format=avr $(ELF)

upload: tools-avr
	$(MAKE) -f sketch.mk upload

# arduino-mk's upload runs `$(MAKE) reset` and `$(MAKE) do_upload`, which land here: pass them on.
reset do_upload do_eeprom error_on_caterina:
	$(MAKE) -f sketch.mk $@

$(HOST_TEST): test/vectors_test.cpp test/fake_hal.h $(CORE_SRCS) $(CORE_HDRS)
	@mkdir -p $(dir $@)
	$(CXX) $(HOST_CXXFLAGS) -Ivergecal_rig test/vectors_test.cpp $(CORE_SRCS) -o $@

host-test: $(HOST_TEST)
	./$(HOST_TEST) $(VECTORS)

$(SIM): $(wildcard simavr/*.c simavr/*.h) | tools-sim
	@mkdir -p $(dir $@)
	$(CC) $(SIM_CFLAGS) $$(pkg-config --cflags simavr) $(wildcard simavr/*.c) -o $@ \
	  $$(pkg-config --libs simavr) -lelf -lutil

simavr: $(SIM)

test: host-test sketch size simavr

clean:
	rm -rf build-nano build-host build-sim
