#include "axis.h"

namespace vergecal {

void AxisMotion::reset() { *this = AxisMotion(); }

void AxisMotion::stop() { target_ = pulses_ != 0 ? position_ + direction_ : position_; }

void AxisMotion::poll(Hal& hal, uint8_t axis, uint32_t now_us) {
  if (!busy()) {
    // Idle: forget the schedule once the next pulse would have been due, so a new move starts
    // at once but never sooner than one interval after the last pulse.
    if (started_ && static_cast<int32_t>(now_us - next_us_) >= 0) started_ = false;
    return;
  }
  if (started_ && static_cast<int32_t>(now_us - next_us_) < 0) return;
  if (pulses_ == 0) {
    direction_ = target_ > position_ ? 1 : -1;
    hal.set_direction(axis, direction_ > 0);
  }
  hal.step_pulse(axis);
  if (++pulses_ == PULSES_PER_STEP) {
    position_ = static_cast<int16_t>(position_ + direction_);
    pulses_ = 0;
  }
  // Keep the rate: the next pulse one interval after this one was due, but never a burst to
  // catch up after a stall (a late loop loses time instead).
  next_us_ = started_ ? next_us_ + PULSE_INTERVAL_US : now_us + PULSE_INTERVAL_US;
  if (static_cast<int32_t>(now_us - next_us_) >= 0) next_us_ = now_us + PULSE_INTERVAL_US;
  started_ = true;
}

}  // namespace vergecal
