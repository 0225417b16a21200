# Builds the sketch vergecal_rig/ for an Arduino Nano (ATmega328P) with Debian's arduino-mk.
# Called by hw/firmware/Makefile (`make`, `make upload`); output in build-nano/.
ARDUINO_DIR   ?= /usr/share/arduino
ARDMK_DIR     ?= /usr/share/arduino
AVR_TOOLS_DIR ?= /usr
BOARD_TAG     = nano
BOARD_SUB     = atmega328
MONITOR_PORT  ?= /dev/ttyUSB0
# Debian's avrdude configuration (arduino-mk would look for $(AVR_TOOLS_DIR)/etc/avrdude.conf).
AVRDUDE_CONF  ?= /etc/avrdude.conf
TARGET        = vergecal_rig
OBJDIR        = build-nano
# No sketchbook or preferences from $HOME: the build depends on the checkout only.
ARDUINO_SKETCHBOOK = $(CURDIR)/build-nano/sketchbook
USER_LIB_PATH      = $(CURDIR)/build-nano/sketchbook/libraries
ARDUINO_LIBS  =
LOCAL_INO_SRCS = vergecal_rig/vergecal_rig.ino
LOCAL_CPP_SRCS = $(wildcard vergecal_rig/*.cpp)
LOCAL_C_SRCS   =
LOCAL_CC_SRCS  =
LOCAL_AS_SRCS  =
LOCAL_PDE_SRCS =
# Motion settings (config.h): `make PULSES_PER_STEP=8 STEP_PERIOD_US=50000`.
ifdef PULSES_PER_STEP
CPPFLAGS      += -DVC_PULSES_PER_STEP=$(PULSES_PER_STEP)
endif
ifdef STEP_PERIOD_US
CPPFLAGS      += -DVC_STEP_PERIOD_US=$(STEP_PERIOD_US)UL
endif
# A TX ring that holds a whole line, so a TEL does not stall the loop (and the step pulses).
CPPFLAGS      += -Ivergecal_rig -DSERIAL_TX_BUFFER_SIZE=160
# Debian's avr-gcc 5.4 defines DECIMAL_DIG in <float.h> for C99 only, and the Arduino 1.8.7 core's
# WString.cpp needs it in C++: give it the compiler's own value.
CPPFLAGS      += -DDECIMAL_DIG=__DECIMAL_DIG__
CXXFLAGS      += -Wall

include $(ARDMK_DIR)/Arduino.mk
