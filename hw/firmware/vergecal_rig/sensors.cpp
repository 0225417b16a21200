#include "sensors.h"

#include "config.h"

namespace vergecal {

int32_t adc_to_mv(uint16_t counts) {
  // (counts + 1/2) * Vref / 1024, rounded to the nearest millivolt.
  return (static_cast<int32_t>(2 * counts + 1) * ADC_REFERENCE_MV + ADC_FULL_SCALE) /
         (2 * static_cast<int32_t>(ADC_FULL_SCALE));
}

int16_t lm35_dc(uint16_t counts) { return static_cast<int16_t>(adc_to_mv(counts)); }

int16_t supply_cv(uint16_t counts) {
  // (counts + 1/2) * Vref / 1024 * ratio, in centivolts (Vref in mV / 10), rounded.
  const int32_t denominator = 2 * static_cast<int32_t>(ADC_FULL_SCALE) * 10;
  return static_cast<int16_t>(
      (static_cast<int32_t>(2 * counts + 1) * ADC_REFERENCE_MV * SUPPLY_DIVIDER_RATIO +
       denominator / 2) /
      denominator);
}

bool dht11_decode(const uint8_t bytes[5], AirReading* reading) {
  const uint8_t sum = static_cast<uint8_t>(bytes[0] + bytes[1] + bytes[2] + bytes[3]);
  if (sum != bytes[4]) return false;
  reading->rh_pct = bytes[0];
  reading->air_c = (bytes[3] & 0x80) ? -static_cast<int16_t>(bytes[2]) : bytes[2];
  return true;
}

bool ThresholdRun::update(int16_t value, int16_t limit) {
  if (value == SENSOR_NAN || value < limit) {
    run_ = 0;
    return false;
  }
  if (run_ < THRESHOLD_RUN) ++run_;
  return run_ == THRESHOLD_RUN;
}

}  // namespace vergecal
