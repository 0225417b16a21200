#include "controller.h"

#include <string.h>

#include "config.h"

namespace vergecal {

namespace {

enum Command : uint8_t {
  CMD_MOVE,
  CMD_GOTO,
  CMD_VERGE,
  CMD_HOME,
  CMD_STOP,
  CMD_LIMIT,
  CMD_SHUTDOWN,
  CMD_PING,
  CMD_STATUS,
  CMD_COUNT,
  CMD_UNKNOWN = CMD_COUNT,
};

struct CommandSpec {
  const char* name;
  uint8_t argc;
  bool in_shutdown;  // accepted in SHUTDOWN
};

// Indexed by Command.
const CommandSpec COMMANDS[CMD_COUNT] = {
    {"MOVE", 2, false}, {"GOTO", 2, false},    {"VERGE", 1, false},
    {"HOME", 0, false}, {"STOP", 0, true},     {"LIMIT", 3, false},
    {"SHUTDOWN", 0, true}, {"PING", 0, true}, {"STATUS", 0, true},
};

const char* const TEMPERATURE_NAMES[TEMP_COUNT] = {"cpu", "ssd", "bat"};
const int16_t TEMPERATURE_LIMITS_DC[TEMP_COUNT] = {CPU_LIMIT_DC, SSD_LIMIT_DC, BAT_LIMIT_DC};

uint8_t find_command(const Token& type) {
  for (uint8_t i = 0; i < CMD_COUNT; ++i) {
    if (type.equals(COMMANDS[i].name)) return i;
  }
  return CMD_UNKNOWN;
}

bool parse_axis(const Token& token, uint8_t* axis) {
  if (token.equals("L")) {
    *axis = AXIS_L;
  } else if (token.equals("R")) {
    *axis = AXIS_R;
  } else {
    return false;
  }
  return true;
}

bool due(uint32_t now, uint32_t when) { return static_cast<int32_t>(now - when) >= 0; }

// The next time of a periodic task: one period on, or one period from now after a stall.
uint32_t next_time(uint32_t when, uint32_t period, uint32_t now) {
  when += period;
  return due(now, when) ? now + period : when;
}

}  // namespace

void Controller::begin() {
  const uint32_t now = hal_.millis();
  for (AxisMotion& axis : axes_) axis.reset();
  mode_ = Mode::RUN;
  bad_lines_ = 0;
  last_length_ = 0;
  host_seen_ms_ = now;  // the watchdog counts from the reset
  next_tel_ms_ = now + TEL_PERIOD_MS;
  next_air_ms_ = now + AIR_FIRST_MS;  // the DHT11 needs a second after power-up
  air_started_ = false;
  hal_.set_power_off(false);
  for (uint8_t a = 0; a < AXIS_COUNT; ++a) hal_.set_enable(a, true);
  drivers_enabled_ = true;
  send_event("BOOT", nullptr);
}

const char* Controller::state_name() const {
  switch (mode_) {
    case Mode::SHUTDOWN: return "SHUTDOWN";
    case Mode::WDOG: return "WDOG";
    case Mode::RUN: break;
  }
  return any_axis_busy() ? "MOVING" : "IDLE";
}

bool Controller::any_axis_busy() const { return axes_[AXIS_L].busy() || axes_[AXIS_R].busy(); }

void Controller::receive(uint8_t byte) {
  if (!rx_.push(byte)) return;
  if (rx_.overflowed()) {
    ++bad_lines_;  // too_long
    return;
  }
  handle_line(rx_.line(), rx_.length());
}

void Controller::handle_line(const char* line, uint8_t length) {
  Frame frame;
  if (decode_frame(line, length, &frame) != FrameStatus::OK) {
    ++bad_lines_;
    return;
  }
  host_seen_ms_ = hal_.millis();
  if (mode_ == Mode::WDOG) mode_ = Mode::RUN;

  if (line[length - 1] == '\r') --length;
  if (length == last_length_ && memcmp(line, last_line_, length) == 0) {
    // A retransmission: the same reply again, nothing carried out again.
    send_reply(frame.seq);
    if (last_reply_ == Reply::ACK && last_command_ == CMD_STATUS) send_status();
    return;
  }
  memcpy(last_line_, line, length);
  last_length_ = length;
  carry_out(frame);
}

void Controller::carry_out(const Frame& frame) {
  // Checked in this order: the command, its arguments, the state, the limits.
  const uint8_t command = find_command(frame.type);
  Arguments args = {0, 0, 0};
  Reply reply;
  if (command == CMD_UNKNOWN) {
    reply = Reply::NAK_UNKNOWN;
  } else if (!parse_arguments(frame, command, &args)) {
    reply = Reply::NAK_ARGS;
  } else if (mode_ == Mode::SHUTDOWN && !COMMANDS[command].in_shutdown) {
    reply = Reply::NAK_SHUTDOWN;
  } else {
    reply = run(command, args);
  }
  last_reply_ = reply;
  last_command_ = command;
  memcpy(last_type_, frame.type.text, frame.type.length);
  last_type_[frame.type.length] = '\0';

  send_reply(frame.seq);
  if (reply != Reply::ACK) return;
  if (command == CMD_STATUS) send_status();
  if (command == CMD_SHUTDOWN && mode_ != Mode::SHUTDOWN) enter_shutdown("host");
}

bool Controller::parse_arguments(const Frame& frame, uint8_t command, Arguments* args) {
  if (frame.argc != COMMANDS[command].argc) return false;
  switch (command) {
    case CMD_MOVE:
    case CMD_GOTO:
      return parse_axis(frame.args[0], &args->axis) && parse_int16(frame.args[1], &args->a);
    case CMD_VERGE:
      return parse_int16(frame.args[0], &args->a);
    case CMD_LIMIT:
      return parse_axis(frame.args[0], &args->axis) && parse_int16(frame.args[1], &args->a) &&
             parse_int16(frame.args[2], &args->b) && args->a <= 0 && args->b >= 0 &&
             args->a >= -LIMIT_ABS && args->b <= LIMIT_ABS;
    default:
      return true;
  }
}

Controller::Reply Controller::run(uint8_t command, const Arguments& args) {
  switch (command) {
    case CMD_MOVE:
    case CMD_GOTO: {
      AxisMotion& axis = axes_[args.axis];
      const int32_t target = command == CMD_MOVE ? int32_t{axis.target()} + args.a : args.a;
      if (!axis.allows(target)) return Reply::NAK_LIMIT;
      axis.set_target(static_cast<int16_t>(target));
      return Reply::ACK;
    }
    case CMD_VERGE: {
      const int32_t left = int32_t{axes_[AXIS_L].target()} + args.a;
      const int32_t right = int32_t{axes_[AXIS_R].target()} + args.a;
      if (!axes_[AXIS_L].allows(left) || !axes_[AXIS_R].allows(right)) return Reply::NAK_LIMIT;
      axes_[AXIS_L].set_target(static_cast<int16_t>(left));
      axes_[AXIS_R].set_target(static_cast<int16_t>(right));
      return Reply::ACK;
    }
    case CMD_HOME:
      if (!axes_[AXIS_L].allows(0) || !axes_[AXIS_R].allows(0)) return Reply::NAK_LIMIT;
      for (AxisMotion& a : axes_) a.set_target(0);
      return Reply::ACK;
    case CMD_STOP:
      stop_axes();
      return Reply::ACK;
    case CMD_LIMIT: {
      AxisMotion& axis = axes_[args.axis];
      if (axis.target() < args.a || axis.target() > args.b) return Reply::NAK_LIMIT;
      axis.set_limits(args.a, args.b);
      return Reply::ACK;
    }
    default:  // SHUTDOWN (carried out after its ACK), PING, STATUS
      return Reply::ACK;
  }
}

void Controller::send_reply(uint16_t host_seq) {
  static const char* const NAK_REASONS[] = {"", "unknown", "args", "limit", "shutdown"};
  const bool ack = last_reply_ == Reply::ACK;
  writer_.begin(tx_seq_++, ack ? "ACK" : "NAK");
  writer_.arg_int(host_seq);
  writer_.arg(ack ? last_type_ : NAK_REASONS[static_cast<uint8_t>(last_reply_)]);
  writer_.end();
}

void Controller::send_status() {
  writer_.begin(tx_seq_++, "STA");
  writer_.key_int("l", axes_[AXIS_L].position());
  writer_.key_int("r", axes_[AXIS_R].position());
  writer_.key_int("lt", axes_[AXIS_L].target());
  writer_.key_int("rt", axes_[AXIS_R].target());
  writer_.key_int("lmin", axes_[AXIS_L].lower_limit());
  writer_.key_int("lmax", axes_[AXIS_L].upper_limit());
  writer_.key_int("rmin", axes_[AXIS_R].lower_limit());
  writer_.key_int("rmax", axes_[AXIS_R].upper_limit());
  writer_.key_text("st", state_name());
  writer_.key_uint("bad", bad_lines_);
  writer_.end();
}

void Controller::send_telemetry(uint32_t now_ms) {
  writer_.begin(tx_seq_++, "TEL");
  writer_.key_uint("t", now_ms);
  for (uint8_t s = 0; s < TEMP_COUNT; ++s) {
    writer_.key_fixed(TEMPERATURE_NAMES[s], temperature_dc_[s], 1);
  }
  writer_.key_fixed("air", air_.air_c, 0);
  writer_.key_fixed("rh", air_.rh_pct, 0);
  writer_.key_fixed("v", supply_cv_, 2);
  writer_.key_int("l", axes_[AXIS_L].position());
  writer_.key_int("r", axes_[AXIS_R].position());
  writer_.key_int("lt", axes_[AXIS_L].target());
  writer_.key_int("rt", axes_[AXIS_R].target());
  writer_.key_text("st", state_name());
  writer_.key_uint("bad", bad_lines_);
  writer_.end();
}

void Controller::send_event(const char* what, const char* why) {
  writer_.begin(tx_seq_++, "EVT");
  writer_.arg(what);
  if (why != nullptr) writer_.arg(why);
  writer_.end();
}

void Controller::stop_axes() {
  for (AxisMotion& axis : axes_) axis.stop();
}

void Controller::enter_shutdown(const char* why) {
  stop_axes();
  mode_ = Mode::SHUTDOWN;
  hal_.set_power_off(true);
  send_event("SHUTDOWN", why);
}

void Controller::sample_temperatures() {
  const char* why = nullptr;
  for (uint8_t s = 0; s < TEMP_COUNT; ++s) {
    temperature_dc_[s] = hal_.read_temperature_dc(s);
    if (temperature_runs_[s].update(temperature_dc_[s], TEMPERATURE_LIMITS_DC[s]) &&
        why == nullptr) {
      why = TEMPERATURE_NAMES[s];
    }
  }
  supply_cv_ = hal_.read_supply_cv();
  if (why != nullptr && mode_ != Mode::SHUTDOWN) enter_shutdown(why);
}

void Controller::sample_air(uint32_t now_ms) {
  if (!air_started_) {
    if (!due(now_ms, next_air_ms_)) return;
    hal_.air_start();
    air_started_ = true;
    air_started_ms_ = now_ms;
    return;
  }
  if (now_ms - air_started_ms_ < AIR_START_MS) return;
  air_started_ = false;
  next_air_ms_ = next_time(next_air_ms_, AIR_PERIOD_MS, now_ms);
  air_ = hal_.air_read();
  if (humidity_run_.update(air_.rh_pct, RH_LIMIT_PCT) && mode_ != Mode::SHUTDOWN) {
    enter_shutdown("rh");
  }
}

void Controller::poll() {
  const uint32_t now_us = hal_.micros();
  for (uint8_t a = 0; a < AXIS_COUNT; ++a) axes_[a].poll(hal_, a, now_us);

  const uint32_t now_ms = hal_.millis();
  if (mode_ == Mode::SHUTDOWN && drivers_enabled_ && !any_axis_busy()) {
    for (uint8_t a = 0; a < AXIS_COUNT; ++a) hal_.set_enable(a, false);
    drivers_enabled_ = false;
  }
  if (mode_ == Mode::RUN && now_ms - host_seen_ms_ >= WATCHDOG_MS) {
    stop_axes();
    mode_ = Mode::WDOG;
    send_event("WDOG", nullptr);
  }
  sample_air(now_ms);
  if (due(now_ms, next_tel_ms_)) {
    next_tel_ms_ = next_time(next_tel_ms_, TEL_PERIOD_MS, now_ms);
    sample_temperatures();
    send_telemetry(now_ms);
  }
}

}  // namespace vergecal
