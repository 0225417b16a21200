// Sensor arithmetic: ADC conversions, the DHT11 frame, threshold runs. Integer only.
#ifndef VERGECAL_SENSORS_H
#define VERGECAL_SENSORS_H

#include <stdint.h>

#include "hal.h"

namespace vergecal {

constexpr uint16_t ADC_FULL_SCALE = 1024;  // 10-bit ADC
constexpr uint16_t ADC_REFERENCE_MV = 1100;  // analogReference(INTERNAL) on the ATmega328P

// Millivolts at the pin for a 10-bit reading, at the centre of the ADC bin.
int32_t adc_to_mv(uint16_t counts);

// LM35 (10 mV per degree C): deci-degrees C for a 10-bit reading (1 mV = 0.1 C).
int16_t lm35_dc(uint16_t counts);

// The supply in centivolts for a 10-bit reading of the divider (SUPPLY_DIVIDER_RATIO).
int16_t supply_cv(uint16_t counts);

// Decode the DHT11's five bytes (humidity, humidity decimal, temperature, temperature decimal,
// checksum). False on a checksum mismatch. Bit 7 of the temperature decimal marks a negative
// temperature (DHT11 clones that report below 0 C).
bool dht11_decode(const uint8_t bytes[5], AirReading* reading);

// Counts readings in a row at or above a limit; SENSOR_NAN breaks a run.
class ThresholdRun {
 public:
  // Add one reading; true when this reading completes THRESHOLD_RUN in a row.
  bool update(int16_t value, int16_t limit);
  void reset() { run_ = 0; }

 private:
  uint8_t run_ = 0;
};

}  // namespace vergecal

#endif  // VERGECAL_SENSORS_H
