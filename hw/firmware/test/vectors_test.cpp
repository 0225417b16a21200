// Host test of the firmware's protocol core: every vector of hw/protocol/vectors.txt, then what
// the vectors cannot say (threshold shutdown, motion timing, TEL formatting, sensor arithmetic).
//
// Usage: vectors_test [path/to/vectors.txt]. Prints "N passed, N failed"; exit status 1 on any
// failure.
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "../vergecal_rig/config.h"
#include "../vergecal_rig/controller.h"
#include "../vergecal_rig/frame.h"
#include "../vergecal_rig/line_writer.h"
#include "../vergecal_rig/sensors.h"
#include "fake_hal.h"

using namespace vergecal;

namespace {

int g_passed = 0;
int g_failed = 0;

bool check(bool ok, const std::string& what) {
  if (ok) {
    ++g_passed;
  } else {
    ++g_failed;
    std::printf("FAIL %s\n", what.c_str());
  }
  return ok;
}

std::vector<std::string> split(const std::string& text, const std::string& sep) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t end = text.find(sep, start);
    if (end == std::string::npos) {
      out.push_back(text.substr(start));
      return out;
    }
    out.push_back(text.substr(start, end - start));
    start = end + sep.size();
  }
}

std::string join(const std::vector<std::string>& parts, const std::string& sep) {
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) out += (i ? sep : "") + parts[i];
  return out;
}

// The escapes of vectors.txt: \n \r \t \\ \xNN.
std::string unescape(const std::string& text) {
  std::string out;
  for (size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '\\' || i + 1 == text.size()) {
      out += text[i];
      continue;
    }
    const char c = text[++i];
    if (c == 'n') out += '\n';
    else if (c == 'r') out += '\r';
    else if (c == 't') out += '\t';
    else if (c == '\\') out += '\\';
    else if (c == 'x' && i + 2 < text.size() + 1) {
      out += static_cast<char>(std::stoi(text.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else {
      out += '\\';
      out += c;
    }
  }
  return out;
}

std::string token_text(const Token& t) { return std::string(t.text, t.length); }

// "OK <seq> <TYPE> args..." or "BAD <reason>", as the vectors write a decode result.
std::string describe_decode(const std::string& line) {
  Frame frame;
  const FrameStatus status = decode_frame(line.data(), line.size(), &frame);
  if (status != FrameStatus::OK) return std::string("BAD ") + frame_status_name(status);
  std::string out = "OK " + std::to_string(frame.seq) + " " + token_text(frame.type);
  for (uint8_t i = 0; i < frame.argc; ++i) out += " " + token_text(frame.args[i]);
  return out;
}

class StringSink : public LineSink {
 public:
  std::string text;
  void write(const char* data, uint8_t length) override { text.append(data, length); }
};

// Frame a message the way the host does; "seq TYPE args..." -> the line with '\n'.
std::string encode_line(uint16_t seq, const std::string& type, const std::vector<std::string>& args) {
  StringSink sink;
  LineWriter writer(sink);
  writer.begin(seq, type.c_str());
  for (const std::string& a : args) writer.arg(a.c_str());
  writer.end();
  return sink.text;
}

// One controller on a fake HAL, driven like the vectors' sessions.
class Rig {
 public:
  FakeHal hal;
  Controller controller{hal};
  uint16_t host_seq = 0;  // seq of the last good host line
  std::string host_partial;

  Rig() {
    controller.begin();
    hal.take_lines();  // EVT BOOT
  }

  // Feed bytes, tracking the host seq of the good lines in them. Only `advance` runs the
  // periodic work (as the vectors' `wait`), so no pulse is sent between two commands.
  void feed(const std::string& bytes) {
    for (char c : bytes) {
      host_partial += c;
      if (c == '\n') {
        Frame frame;
        std::string line = host_partial.substr(0, host_partial.size() - 1);
        if (decode_frame(line.data(), line.size(), &frame) == FrameStatus::OK) host_seq = frame.seq;
        host_partial.clear();
      }
      controller.receive(static_cast<uint8_t>(c));
    }
  }

  void send(const std::string& command) {
    std::vector<std::string> words = split(command, " ");
    const std::string type = words[0];
    words.erase(words.begin());
    feed(encode_line(static_cast<uint16_t>(host_seq + 1), type, words));
  }

  void advance(uint32_t ms) {
    for (uint32_t i = 0; i < ms; ++i) {
      ++hal.now_ms;
      controller.poll();
    }
  }

  // Output lines since the last call, as "TYPE args..." (seq and CRC checked for form).
  std::vector<std::string> messages(bool with_tel = false) {
    std::vector<std::string> out;
    for (const std::string& line : hal.take_lines()) {
      Frame frame;
      if (!check(decode_frame(line.data(), line.size(), &frame) == FrameStatus::OK,
                 "controller line is well framed: " + line)) {
        continue;
      }
      check(frame.seq == next_controller_seq_, "controller seq +1 per line: " + line);
      next_controller_seq_ = static_cast<uint16_t>(frame.seq + 1);
      std::string text = token_text(frame.type);
      for (uint8_t i = 0; i < frame.argc; ++i) text += " " + token_text(frame.args[i]);
      if (with_tel || text.rfind("TEL ", 0) != 0) out.push_back(text);
    }
    return out;
  }

  // The fields of the latest TEL in the output since the last call ({} if none).
  std::map<std::string, std::string> last_tel() {
    std::map<std::string, std::string> fields;
    for (const std::string& m : messages(true)) {
      if (m.rfind("TEL ", 0) != 0) continue;
      fields.clear();
      for (const std::string& kv : split(m.substr(4), " ")) {
        const size_t eq = kv.find('=');
        fields[kv.substr(0, eq)] = kv.substr(eq + 1);
      }
    }
    return fields;
  }

 private:
  uint16_t next_controller_seq_ = 1;  // 0 was EVT BOOT
};

// Does an actual message match an expectation? STA compares key=value as a subset.
bool matches(const std::string& expected, const std::string& actual) {
  if (expected.rfind("STA", 0) != 0) return expected == actual;
  if (actual.rfind("STA", 0) != 0) return false;
  std::vector<std::string> have = split(actual, " ");
  for (const std::string& want : split(expected, " ")) {
    bool found = false;
    for (const std::string& h : have) found = found || h == want;
    if (!found) return false;
  }
  return true;
}

void expect_messages(const std::string& where, const std::string& expected,
                     const std::vector<std::string>& actual) {
  const std::vector<std::string> want =
      expected == "-" ? std::vector<std::string>{} : split(expected, " | ");
  bool ok = want.size() == actual.size();
  for (size_t i = 0; ok && i < want.size(); ++i) ok = matches(want[i], actual[i]);
  check(ok, where + ": expected [" + expected + "], got [" + join(actual, " | ") + "]");
}

void run_vectors(const std::string& path) {
  std::ifstream file(path);
  if (!check(file.good(), "open " + path)) return;
  std::string line;
  int number = 0;
  std::unique_ptr<Rig> rig;
  std::string session;
  std::vector<std::string> pending;  // messages since the last send/raw/expect
  int framing_vectors = 0;
  int sessions = 0;
  while (std::getline(file, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    const std::vector<std::string> f = split(line, "\t");
    const std::string where = path + ":" + std::to_string(number) + " " + session;
    if (f[0] == "decode" || f[0] == "encode") ++framing_vectors;
    if (f[0] == "session") ++sessions;
    if (f[0] == "decode" && f.size() == 3) {
      const std::string got = describe_decode(unescape(f[1]));
      check(got == f[2], where + " decode: expected [" + f[2] + "], got [" + got + "]");
    } else if (f[0] == "encode" && f.size() == 3) {
      std::vector<std::string> words = split(f[1], " ");
      const uint16_t seq = static_cast<uint16_t>(std::stoul(words[0]));
      const std::string type = words[1];
      words.erase(words.begin(), words.begin() + 2);
      const std::string got = encode_line(seq, type, words);
      check(got == f[2] + "\n", where + " encode: expected [" + f[2] + "], got [" + got + "]");
    } else if (f[0] == "session" && f.size() == 2) {
      if (rig) expect_messages(where + " end of session", "-", pending);
      rig.reset(new Rig());
      session = f[1];
      pending.clear();
    } else if (rig && f[0] == "send" && f.size() == 3) {
      expect_messages(where + " before send", "-", pending);
      rig->send(f[1]);
      expect_messages(where + " send " + f[1], f[2], rig->messages());
      pending.clear();
    } else if (rig && f[0] == "raw" && f.size() == 3) {
      expect_messages(where + " before raw", "-", pending);
      rig->feed(unescape(f[1]));
      expect_messages(where + " raw " + f[1], f[2], rig->messages());
      pending.clear();
    } else if (rig && f[0] == "wait" && f.size() == 2) {
      rig->advance(static_cast<uint32_t>(std::stoul(f[1])));
      for (const std::string& m : rig->messages()) pending.push_back(m);
    } else if (rig && f[0] == "expect" && f.size() == 2) {
      expect_messages(where + " expect", f[1], pending);
      pending.clear();
    } else {
      check(false, where + ": unknown vector line: " + line);
    }
  }
  if (rig) expect_messages(path + " end of session " + session, "-", pending);
  check(framing_vectors > 0 && sessions > 0, "vectors.txt has framing vectors and sessions");
  std::printf("vectors: %d decode/encode, %d sessions\n", framing_vectors, sessions);
}

// ---- what the vectors cannot say

void test_format_fixed() {
  struct Case {
    int32_t value;
    uint8_t decimals;
    const char* text;
  };
  const Case cases[] = {{0, 1, "0.0"},       {412, 1, "41.2"},     {-5, 1, "-0.5"},
                        {-123, 1, "-12.3"},  {1205, 2, "12.05"},   {-1, 2, "-0.01"},
                        {29, 0, "29"},       {-40, 0, "-40"},      {100, 1, "10.0"},
                        {-2147483647 - 1, 0, "-2147483648"}};
  for (const Case& c : cases) {
    char out[NUMBER_CHARS];
    format_fixed(out, c.value, c.decimals);
    check(std::string(out) == c.text, std::string("format_fixed -> ") + c.text + ", got " + out);
  }
}

void test_tel_formatting() {
  Rig rig;
  rig.hal.temperature_dc[TEMP_CPU] = SENSOR_NAN;
  rig.hal.temperature_dc[TEMP_SSD] = -123;
  rig.hal.temperature_dc[TEMP_BAT] = -5;
  rig.hal.supply = 1205;
  rig.hal.air = {SENSOR_NAN, SENSOR_NAN};
  rig.advance(TEL_PERIOD_MS);
  std::map<std::string, std::string> tel = rig.last_tel();
  check(tel["t"] == "200", "TEL t=200, got " + tel["t"]);
  check(tel["cpu"] == "nan", "TEL cpu=nan, got " + tel["cpu"]);
  check(tel["ssd"] == "-12.3", "TEL ssd=-12.3, got " + tel["ssd"]);
  check(tel["bat"] == "-0.5", "TEL bat=-0.5, got " + tel["bat"]);
  check(tel["air"] == "nan" && tel["rh"] == "nan", "TEL air/rh nan before the first DHT11 read");
  check(tel["v"] == "12.05", "TEL v=12.05, got " + tel["v"]);
  check(tel["st"] == "IDLE" && tel["bad"] == "0", "TEL st=IDLE bad=0");

  // The DHT11: started after 1 s, read AIR_START_MS later; a failed read stays nan.
  rig.hal.air = {-3, 41};
  rig.advance(AIR_FIRST_MS + AIR_START_MS - TEL_PERIOD_MS);
  check(rig.hal.air_starts == 1, "one DHT11 start after 1 s");
  rig.advance(TEL_PERIOD_MS);
  tel = rig.last_tel();
  check(tel["air"] == "-3" && tel["rh"] == "41", "TEL air=-3 rh=41, got " + tel["air"] + " " +
                                                     tel["rh"]);
  // The order of the fields.
  rig.send("PING");
  rig.advance(TEL_PERIOD_MS);
  std::string line;
  for (const std::string& m : rig.messages(true)) {
    if (m.rfind("TEL", 0) == 0) line = m;
  }
  std::string keys;
  for (const std::string& kv : split(line, " ")) keys += kv.substr(0, kv.find('=')) + " ";
  check(keys == "TEL t cpu ssd bat air rh v l r lt rt st bad ", "TEL field order: " + keys);
}

void test_conversions() {
  // 0.35 V on an LM35 -> 35.0 C (ADC 325 of 1024 at 1.1 V, read at the centre of its bin).
  check(lm35_dc(325) == 350, "lm35_dc(325) == 350, got " + std::to_string(lm35_dc(325)));
  check(lm35_dc(0) == 1, "lm35_dc(0) == 1");
  check(lm35_dc(1023) == 1099, "lm35_dc(1023) == 1099");
  // 12 V through the 16:1 divider: 0.75 V -> ADC 698 -> 12.01 V.
  check(supply_cv(698) == 1201, "supply_cv(698) == 1201, got " + std::to_string(supply_cv(698)));
  check(supply_cv(1023) == 1759, "supply_cv(1023) == 1759, got " +
                                     std::to_string(supply_cv(1023)));

  AirReading r = {0, 0};
  const uint8_t good[5] = {40, 0, 24, 0, 64};
  check(dht11_decode(good, &r) && r.rh_pct == 40 && r.air_c == 24, "dht11_decode 24 C 40 %");
  const uint8_t bad[5] = {40, 0, 24, 0, 65};
  check(!dht11_decode(bad, &r), "dht11_decode rejects a bad checksum");
  const uint8_t negative[5] = {50, 0, 2, 0x80, 180};
  check(dht11_decode(negative, &r) && r.air_c == -2, "dht11_decode negative temperature");
}

// Drive one sensor through a sequence of readings (one per TEL period, or per DHT11 period for
// rh) and report after which reading the controller shut down (0 = never).
int shutdown_after(const std::vector<int16_t>& readings, int which, std::string* event) {
  Rig rig;
  rig.advance(AIR_FIRST_MS + AIR_START_MS - 1);  // just before the first DHT11 reading
  rig.messages();
  for (size_t i = 0; i < readings.size(); ++i) {
    if (which < TEMP_COUNT) {
      rig.hal.temperature_dc[which] = readings[i];
    } else {
      rig.hal.air.rh_pct = readings[i];
    }
    rig.send("PING");  // keep the watchdog fed
    rig.advance(which < TEMP_COUNT ? TEL_PERIOD_MS : AIR_PERIOD_MS);
    for (const std::string& m : rig.messages()) {
      if (m.rfind("EVT SHUTDOWN", 0) == 0) {
        *event = m;
        check(rig.hal.power_off, "power-off line pulled on a threshold shutdown");
        check(std::string(rig.controller.state_name()) == "SHUTDOWN", "state SHUTDOWN latched");
        return static_cast<int>(i + 1);
      }
    }
  }
  check(!rig.hal.power_off, "power-off line released without a shutdown");
  return 0;
}

void test_threshold_shutdown() {
  struct Case {
    int which;
    const char* why;
    int16_t limit;
  };
  const Case cases[] = {{TEMP_CPU, "cpu", 800}, {TEMP_SSD, "ssd", 700}, {TEMP_BAT, "bat", 550},
                        {TEMP_COUNT, "rh", 75}};
  for (const Case& c : cases) {
    const int16_t at = c.limit;
    const int16_t below = static_cast<int16_t>(c.limit - 1);
    std::string event;
    const std::string name = std::string("threshold ") + c.why + ": ";
    check(shutdown_after({at, at, at, at}, c.which, &event) == 3, name + "3 in a row shut down");
    check(event == std::string("EVT SHUTDOWN ") + c.why, name + "event " + event);
    check(shutdown_after({at, at, below, at, at, below}, c.which, &event) == 0,
          name + "2 in a row do not");
    check(shutdown_after({below, below, below, below}, c.which, &event) == 0,
          name + "just below does not");
    check(shutdown_after({at, SENSOR_NAN, at, at, at}, c.which, &event) == 5,
          name + "nan breaks a run");
  }
}

uint32_t ceil_ms(uint64_t us) { return static_cast<uint32_t>((us + 999) / 1000); }

void test_motion_timing() {
  Rig rig;
  rig.send("GOTO L 3");
  check(rig.messages() == std::vector<std::string>{"ACK 1 GOTO"}, "GOTO L 3 acknowledged");
  // The first pulse goes at the first poll (1 ms), the k-th one PULSE_INTERVAL_US after the
  // (k-1)-th one was due; the fake clock ticks in whole ms.
  const uint32_t done_ms =
      ceil_ms(1000 + uint64_t{3u * PULSES_PER_STEP - 1} * PULSE_INTERVAL_US);
  rig.advance(done_ms - 1);
  check(rig.controller.axis(AXIS_L).position() == 2, "position 2 just before the last pulse");
  rig.advance(1);
  check(rig.controller.axis(AXIS_L).position() == 3, "position 3 at the last pulse");
  check(rig.hal.pulses.size() == 3u * PULSES_PER_STEP, "3 logical steps of PULSES_PER_STEP");
  bool outward = true;
  bool spaced = true;
  for (size_t i = 0; i < rig.hal.pulses.size(); ++i) {
    outward = outward && rig.hal.pulses[i].outward && rig.hal.pulses[i].axis == AXIS_L;
    // Due times are exact; the fake clock ticks in whole milliseconds.
    if (i > 0) spaced = spaced && rig.hal.pulses[i].t_us - rig.hal.pulses[i - 1].t_us + 1000 >
                                      PULSE_INTERVAL_US;
  }
  check(outward, "GOTO L 3: left axis, outward");
  check(spaced, "pulses PULSE_INTERVAL_US apart (to the clock tick)");
  rig.advance(TEL_PERIOD_MS);
  std::map<std::string, std::string> tel = rig.last_tel();
  check(tel["l"] == "3" && tel["lt"] == "3" && tel["st"] == "IDLE", "TEL l=3 lt=3 st=IDLE");

  // VERGE -5 converges: both axes inward, 5 steps each (left from 3 to -2).
  rig.hal.pulses.clear();
  rig.send("VERGE -5");
  rig.advance(TEL_PERIOD_MS);
  tel = rig.last_tel();
  check(tel["st"] == "MOVING" && tel["lt"] == "-2" && tel["rt"] == "-5", "TEL while verging");
  rig.advance(1000);
  size_t inward[2] = {0, 0};
  for (const Pulse& p : rig.hal.pulses) inward[p.axis] += p.outward ? 0 : 1;
  check(inward[AXIS_L] == 5u * PULSES_PER_STEP && inward[AXIS_R] == 5u * PULSES_PER_STEP,
        "VERGE -5: 5 steps inward on both axes");
  check(rig.controller.axis(AXIS_L).position() == -2 &&
            rig.controller.axis(AXIS_R).position() == -5,
        "VERGE -5 reaches -2 / -5");

  // STOP in the middle of a step finishes that step, and no more.
  rig.send("HOME");
  rig.advance(1000);
  rig.messages();
  rig.hal.pulses.clear();
  rig.send("GOTO R 5");
  rig.advance(STEP_PERIOD_US / 2000);  // half a logical step
  rig.send("STOP");
  rig.send("STATUS");
  const std::vector<std::string> replies = rig.messages();
  check(replies.size() == 4 && matches("STA r=0 rt=1 st=MOVING", replies[3]),
        "STOP mid-step: target = the step in progress, got " + join(replies, " | "));
  rig.advance(STEP_PERIOD_US / 1000);
  check(rig.controller.axis(AXIS_R).position() == 1 && rig.hal.pulses.size() == PULSES_PER_STEP,
        "STOP mid-step: one whole step, then idle");
  check(std::string(rig.controller.state_name()) == "IDLE", "idle after STOP");
}

void test_watchdog_stops_a_move() {
  Rig rig;
  rig.send("LIMIT L -64 64");
  rig.send("GOTO L 60");
  rig.messages();
  rig.advance(WATCHDOG_MS - 1);
  check(rig.messages().empty(), "no WDOG before WATCHDOG_MS");
  const int16_t before = rig.controller.axis(AXIS_L).position();
  rig.advance(1);
  check(rig.messages() == std::vector<std::string>{"EVT WDOG"}, "EVT WDOG at WATCHDOG_MS");
  rig.advance(3000);
  const AxisMotion& axis = rig.controller.axis(AXIS_L);
  check(axis.position() == axis.target() && axis.position() <= before + 1 && axis.position() < 60,
        "the watchdog stopped the move at " + std::to_string(axis.position()));
  check(std::string(rig.controller.state_name()) == "WDOG", "state WDOG until the host talks");
  check(rig.messages().empty(), "EVT WDOG only once per silence");
  rig.send("PING");
  check(std::string(rig.controller.state_name()) == "IDLE", "a good host line clears WDOG");
}

void test_lines() {
  Rig rig;
  // An over-long line is counted once, and the next line is read normally.
  rig.feed(std::string(300, 'A') + "\n");
  rig.send("STATUS");
  std::vector<std::string> replies = rig.messages();
  check(replies.size() == 2 && matches("STA bad=1", replies[1]), "an over-long line counts once");
  // A retransmitted STATUS is answered again, with a fresh STA.
  rig.feed(encode_line(rig.host_seq, "STATUS", {}));
  replies = rig.messages();
  check(replies.size() == 2 && replies[0] == "ACK 1 STATUS", "retransmitted STATUS answered");
  // A retransmitted SHUTDOWN is not announced twice.
  rig.send("SHUTDOWN");
  rig.feed(encode_line(rig.host_seq, "SHUTDOWN", {}));
  replies = rig.messages();
  check(join(replies, " | ") == "ACK 2 SHUTDOWN | EVT SHUTDOWN host | ACK 2 SHUTDOWN",
        "SHUTDOWN retransmitted: " + join(replies, " | "));
  rig.advance(1);
  check(!rig.hal.enabled[AXIS_L] && !rig.hal.enabled[AXIS_R], "drivers off in SHUTDOWN");
  // Checked in order: command, arguments, state, limits (as hw/serial/firmware_sim.py does).
  rig.send("MOVE L x");
  rig.send("MOVE L 99");
  rig.send("LIMIT L 3 4");
  rig.send("FLY");
  replies = rig.messages();
  check(join(replies, " | ") == "NAK 3 args | NAK 4 shutdown | NAK 5 args | NAK 6 unknown",
        "NAK order in SHUTDOWN: " + join(replies, " | "));
}

void test_boot() {
  FakeHal hal;
  Controller controller(hal);
  controller.begin();
  check(hal.lines.size() == 1 && describe_decode(hal.lines[0]) == "OK 0 EVT BOOT",
        "EVT BOOT with seq 0");
  check(hal.enabled[AXIS_L] && hal.enabled[AXIS_R] && !hal.power_off, "boot: drivers on");
}

}  // namespace

int main(int argc, char** argv) {
  const std::string path = argc > 1 ? argv[1] : "../protocol/vectors.txt";
  run_vectors(path);
  test_format_fixed();
  test_tel_formatting();
  test_conversions();
  test_threshold_shutdown();
  test_motion_timing();
  test_watchdog_stops_a_move();
  test_lines();
  test_boot();
  std::printf("%d passed, %d failed\n", g_passed, g_failed);
  return g_failed == 0 ? 0 : 1;
}
