// A Hal for the host test: a fake clock, recorded pulses and pins, settable sensor readings, and
// the serial output collected as lines.
#ifndef VERGECAL_TEST_FAKE_HAL_H
#define VERGECAL_TEST_FAKE_HAL_H

#include <cstdint>
#include <string>
#include <vector>

#include "../vergecal_rig/hal.h"

namespace vergecal {

struct Pulse {
  uint8_t axis;
  bool outward;
  uint32_t t_us;
};

class FakeHal : public Hal {
 public:
  uint32_t now_ms = 0;
  int16_t temperature_dc[TEMP_COUNT] = {250, 300, 220};
  int16_t supply = 1200;
  AirReading air = {24, 40};
  bool power_off = false;
  bool enabled[AXIS_COUNT] = {false, false};
  bool outward[AXIS_COUNT] = {false, false};
  std::vector<Pulse> pulses;
  std::vector<std::string> lines;  // complete output lines, without '\n'
  int air_starts = 0;

  uint32_t millis() override { return now_ms; }
  uint32_t micros() override { return now_ms * 1000u; }
  void set_enable(uint8_t axis, bool on) override { enabled[axis] = on; }
  void set_direction(uint8_t axis, bool out) override { outward[axis] = out; }
  void step_pulse(uint8_t axis) override { pulses.push_back({axis, outward[axis], micros()}); }
  int16_t read_temperature_dc(uint8_t sensor) override { return temperature_dc[sensor]; }
  int16_t read_supply_cv() override { return supply; }
  void air_start() override { ++air_starts; }
  AirReading air_read() override { return air; }
  void set_power_off(bool off) override { power_off = off; }
  void write(const char* data, uint8_t length) override {
    for (uint8_t i = 0; i < length; ++i) {
      if (data[i] == '\n') {
        lines.push_back(partial_);
        partial_.clear();
      } else {
        partial_ += data[i];
      }
    }
  }

  // The output lines since the last call.
  std::vector<std::string> take_lines() {
    std::vector<std::string> out;
    out.swap(lines);
    return out;
  }

 private:
  std::string partial_;
};

}  // namespace vergecal

#endif  // VERGECAL_TEST_FAKE_HAL_H
