// Tunable constants of the rig controller (protocol timings, motion, thresholds).
//
// Plain C++ (no Arduino headers): shared by the sketch and the host test. Each value can be
// overridden at compile time with -DVC_<NAME>=<value> (e.g. in hw/firmware/sketch.mk).
#ifndef VERGECAL_CONFIG_H
#define VERGECAL_CONFIG_H

#include <stdint.h>

#ifndef VC_PULSES_PER_STEP
#define VC_PULSES_PER_STEP 16  // driver STEP pulses per logical step (5.625 deg of camera yaw)
#endif
#ifndef VC_STEP_PERIOD_US
#define VC_STEP_PERIOD_US 100000UL  // time of one logical step: 10 logical steps per second
#endif

namespace vergecal {

constexpr uint8_t PULSES_PER_STEP = VC_PULSES_PER_STEP;
constexpr uint32_t STEP_PERIOD_US = VC_STEP_PERIOD_US;
constexpr uint32_t PULSE_INTERVAL_US = STEP_PERIOD_US / PULSES_PER_STEP;
static_assert(PULSES_PER_STEP >= 1, "at least one driver pulse per logical step");
static_assert(PULSE_INTERVAL_US >= 100, "pulse interval below 100 us");

constexpr uint32_t WATCHDOG_MS = 2000;     // host silence that stops the motors
constexpr uint32_t TEL_PERIOD_MS = 200;    // TEL heartbeat, and LM35 / supply sampling
constexpr uint32_t AIR_FIRST_MS = 1000;    // first DHT11 start after reset (its power-up time)
constexpr uint32_t AIR_PERIOD_MS = 2000;   // DHT11 sampling (the sensor allows 1 Hz at most)
constexpr uint32_t AIR_START_MS = 20;      // DHT11 start signal: host pulls the line low >= 18 ms

constexpr int16_t LIMIT_ABS = 64;          // soft limits lie within +-LIMIT_ABS logical steps
constexpr int16_t DEFAULT_LIMIT = 8;       // soft limits after reset: -8..8

// Shutdown thresholds: SHUTDOWN when THRESHOLD_RUN readings in a row are at or above them.
constexpr int16_t CPU_LIMIT_DC = 800;      // deci-degrees C (80.0 C)
constexpr int16_t SSD_LIMIT_DC = 700;      // 70.0 C
constexpr int16_t BAT_LIMIT_DC = 550;      // 55.0 C
constexpr int16_t RH_LIMIT_PCT = 75;       // percent
constexpr uint8_t THRESHOLD_RUN = 3;

// Supply divider on A3: R1 = 150 kOhm (to the supply), R2 = 10 kOhm (to ground), 100 nF across
// R2. Ratio 16: 12 V reads 0.75 V at the pin; full scale (1.1 V reference) is 17.6 V.
constexpr uint16_t SUPPLY_DIVIDER_RATIO = 16;

}  // namespace vergecal

#endif  // VERGECAL_CONFIG_H
