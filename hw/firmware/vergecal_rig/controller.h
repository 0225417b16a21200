// The rig controller: the protocol of hw/protocol/PROTOCOL.md on top of a Hal.
//
// Commands and replies, soft limits, the watchdog, retransmission, the threshold shutdown, TEL /
// STA / EVT lines and the motion of both axes. Plain C++, no Arduino headers, no allocation: the
// sketch and the host test run the same code.
#ifndef VERGECAL_CONTROLLER_H
#define VERGECAL_CONTROLLER_H

#include <stdint.h>

#include "axis.h"
#include "frame.h"
#include "hal.h"
#include "line_writer.h"
#include "sensors.h"

namespace vergecal {

class Controller {
 public:
  explicit Controller(Hal& hal) : hal_(hal), writer_(hal) {}

  // Start after a reset: drivers on, power line released, limits -8..8, EVT BOOT.
  void begin();
  // One byte received on the serial line; a complete line is answered at once.
  void receive(uint8_t byte);
  // Periodic work (call every loop): pulses, watchdog, sensors, thresholds, TEL.
  void poll();

  const AxisMotion& axis(uint8_t axis) const { return axes_[axis]; }
  uint32_t bad_lines() const { return bad_lines_; }
  const char* state_name() const;

 private:
  enum class Mode : uint8_t { RUN, WDOG, SHUTDOWN };
  enum class Reply : uint8_t { ACK, NAK_UNKNOWN, NAK_ARGS, NAK_LIMIT, NAK_SHUTDOWN };

  void handle_line(const char* line, uint8_t length);
  // The parsed arguments of a command: an axis and up to two numbers.
  struct Arguments {
    uint8_t axis;
    int16_t a;
    int16_t b;
  };

  void carry_out(const Frame& frame);
  static bool parse_arguments(const Frame& frame, uint8_t command, Arguments* args);
  Reply run(uint8_t command, const Arguments& args);
  void send_reply(uint16_t host_seq);
  void send_status();
  void send_telemetry(uint32_t now_ms);
  void send_event(const char* what, const char* why);
  void stop_axes();
  void enter_shutdown(const char* why);
  void sample_temperatures();
  void sample_air(uint32_t now_ms);
  bool any_axis_busy() const;

  Hal& hal_;
  LineWriter writer_;
  LineBuffer rx_;
  AxisMotion axes_[AXIS_COUNT];
  Mode mode_ = Mode::RUN;
  uint16_t tx_seq_ = 0;
  uint32_t bad_lines_ = 0;
  uint32_t host_seen_ms_ = 0;
  uint32_t next_tel_ms_ = 0;
  uint32_t next_air_ms_ = 0;
  uint32_t air_started_ms_ = 0;
  bool air_started_ = false;
  bool drivers_enabled_ = false;

  // Latest readings (SENSOR_NAN until read).
  int16_t temperature_dc_[TEMP_COUNT] = {SENSOR_NAN, SENSOR_NAN, SENSOR_NAN};
  int16_t supply_cv_ = SENSOR_NAN;
  AirReading air_ = {SENSOR_NAN, SENSOR_NAN};
  ThresholdRun temperature_runs_[TEMP_COUNT];
  ThresholdRun humidity_run_;

  // The previous good command line and its reply, to answer a retransmission again.
  char last_line_[MAX_LINE_BYTES];
  uint8_t last_length_ = 0;
  Reply last_reply_ = Reply::ACK;
  uint8_t last_command_ = 0;
  char last_type_[MAX_TYPE_CHARS + 1] = {0};
};

}  // namespace vergecal

#endif  // VERGECAL_CONTROLLER_H
