// Motion bookkeeping of one stepper axis: position, target, soft limits, non-blocking pulses.
//
// Positions and targets are in logical steps; a logical step is PULSES_PER_STEP driver pulses,
// one every PULSE_INTERVAL_US. The position counts a step when its last pulse is sent.
#ifndef VERGECAL_AXIS_H
#define VERGECAL_AXIS_H

#include <stdint.h>

#include "config.h"
#include "hal.h"

namespace vergecal {

class AxisMotion {
 public:
  void reset();  // position 0, target 0, limits -DEFAULT_LIMIT..DEFAULT_LIMIT

  int16_t position() const { return position_; }
  int16_t target() const { return target_; }
  int16_t lower_limit() const { return min_; }
  int16_t upper_limit() const { return max_; }
  bool busy() const { return pulses_ != 0 || position_ != target_; }
  bool allows(int32_t target) const { return target >= min_ && target <= max_; }

  void set_target(int16_t target) { target_ = target; }
  void set_limits(int16_t lo, int16_t hi) {
    min_ = lo;
    max_ = hi;
  }
  // Stop at once: the target becomes the position, or the end of the logical step in progress
  // (fewer than PULSES_PER_STEP pulses away), so positions stay whole logical steps.
  void stop();

  // Send the next pulse when it is due. Call often (every loop).
  void poll(Hal& hal, uint8_t axis, uint32_t now_us);

 private:
  int16_t position_ = 0;
  int16_t target_ = 0;
  int16_t min_ = -DEFAULT_LIMIT;
  int16_t max_ = DEFAULT_LIMIT;
  uint8_t pulses_ = 0;  // pulses sent of the logical step in progress
  int8_t direction_ = 0;  // +1 outward, -1 inward: of the step in progress
  bool started_ = false;  // next_us_ is meaningful (a pulse was sent since the last idle)
  uint32_t next_us_ = 0;
};

}  // namespace vergecal

#endif  // VERGECAL_AXIS_H
