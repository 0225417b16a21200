// The hardware abstraction the controller core runs on.
//
// The sketch implements it with Arduino calls (vergecal_rig.ino), the host test with fakes
// (hw/firmware/test/fake_hal.h). Plain C++, no Arduino headers.
#ifndef VERGECAL_HAL_H
#define VERGECAL_HAL_H

#include <stdint.h>

#include "line_writer.h"

namespace vergecal {

enum Axis : uint8_t { AXIS_L = 0, AXIS_R = 1, AXIS_COUNT = 2 };

// The three LM35 sensors, in TEL order.
enum TemperatureSensor : uint8_t { TEMP_CPU = 0, TEMP_SSD = 1, TEMP_BAT = 2, TEMP_COUNT = 3 };

// A reading that is not available (a sensor that does not answer): TEL prints "nan".
constexpr int16_t SENSOR_NAN = -32768;

// One DHT11 reading: whole degrees C and whole percent, SENSOR_NAN when the sensor did not answer.
struct AirReading {
  int16_t air_c;
  int16_t rh_pct;
};

// Serial output comes from LineSink::write: the bytes of one line, in pieces (ending with '\n').
class Hal : public LineSink {
 public:
  // Clocks since reset; both wrap (the core compares them with unsigned differences).
  virtual uint32_t millis() = 0;
  virtual uint32_t micros() = 0;

  // Stepper drivers. `outward` is the positive direction (diverging).
  virtual void set_enable(uint8_t axis, bool enabled) = 0;
  virtual void set_direction(uint8_t axis, bool outward) = 0;
  virtual void step_pulse(uint8_t axis) = 0;  // one STEP pulse (rising edge moves the driver)

  // Sensors. LM35 temperature in deci-degrees C, supply in centivolts, or SENSOR_NAN.
  virtual int16_t read_temperature_dc(uint8_t sensor) = 0;
  virtual int16_t read_supply_cv() = 0;
  // DHT11 in two phases so the core never blocks for the 18 ms start signal: air_start() pulls
  // the data line low, air_read() (AIR_START_MS later) releases it and reads the 40 bits.
  virtual void air_start() = 0;
  virtual AirReading air_read() = 0;

  // The power-off line to the canister's power board: true asks it to shut the computer down.
  virtual void set_power_off(bool off) = 0;

 protected:
  ~Hal() = default;  // not deleted through the interface (no operator delete on the AVR)
};

}  // namespace vergecal

#endif  // VERGECAL_HAL_H
