// Arduino Nano pin map of the rig controller (used by the sketch only; the core never sees pins).
#ifndef VERGECAL_PINS_H
#define VERGECAL_PINS_H

#include <Arduino.h>

namespace pins {

// Stepper drivers (A4988 / DRV8825 style): STEP rising edge, DIR high = outward, EN low = on.
const uint8_t STEP[2] = {2, 5};  // left, right
const uint8_t DIR[2] = {3, 6};
const uint8_t ENABLE[2] = {4, 7};

const uint8_t DHT11_DATA = 8;  // DHT11 data line (10 kOhm pull-up to 5 V)
const uint8_t POWER_OFF = 9;   // high asks the canister's power board to shut the computer down

// LM35 outputs (10 mV/C) and the supply divider, against the internal 1.1 V reference.
const uint8_t TEMPERATURE[3] = {A0, A1, A2};  // CPU heat sink, SSD, batteries
const uint8_t SUPPLY = A3;                    // 150 kOhm / 10 kOhm divider (ratio 16)

}  // namespace pins

#endif  // VERGECAL_PINS_H
