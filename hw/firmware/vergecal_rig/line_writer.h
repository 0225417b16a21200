// Building outgoing lines: "<seq> <TYPE>[ <arg>]...*<crc>\n", streamed to a sink piece by piece
// with the CRC computed on the way (no line buffer), and decimal formatting with integer
// arithmetic (avr-libc's printf has no %f).
#ifndef VERGECAL_LINE_WRITER_H
#define VERGECAL_LINE_WRITER_H

#include <stdint.h>

namespace vergecal {

// Room for any formatted number: "-2147483648" or "-214748364.8" plus NUL.
constexpr uint8_t NUMBER_CHARS = 13;

// Format `value` / 10^decimals with exactly `decimals` decimals ("-0.5", "12.05"); SENSOR_NAN
// is not special here. Returns the number of characters written (a NUL follows them).
uint8_t format_fixed(char* out, int32_t value, uint8_t decimals);

// Format an unsigned integer. Returns the number of characters written (a NUL follows them).
uint8_t format_uint(char* out, uint32_t value);

// Where a LineWriter sends its bytes.
class LineSink {
 public:
  virtual void write(const char* data, uint8_t length) = 0;

 protected:
  ~LineSink() = default;
};

// One line at a time: begin(), then arguments, then end() which adds "*CRC\n".
class LineWriter {
 public:
  explicit LineWriter(LineSink& sink) : sink_(sink) {}

  void begin(uint16_t seq, const char* type);
  void arg(const char* text);                                 // " text"
  void arg_int(int32_t value);                                // " -12"
  void key_text(const char* key, const char* text);           // " key=text"
  void key_int(const char* key, int32_t value);               // " key=-12"
  void key_uint(const char* key, uint32_t value);             // " key=1200"
  // " key=12.3" for value 123 and 1 decimal, or " key=nan" when value is SENSOR_NAN.
  void key_fixed(const char* key, int16_t value, uint8_t decimals);
  void end();

 private:
  void put(const char* data, uint8_t length);
  void put_text(const char* text);

  LineSink& sink_;
  uint16_t crc_ = 0;
};

}  // namespace vergecal

#endif  // VERGECAL_LINE_WRITER_H
