#include "line_writer.h"

#include <string.h>

#include "crc16.h"
#include "hal.h"

namespace vergecal {

uint8_t format_uint(char* out, uint32_t value) {
  char digits[10];
  uint8_t n = 0;
  do {
    digits[n++] = static_cast<char>('0' + value % 10);
    value /= 10;
  } while (value != 0);
  for (uint8_t i = 0; i < n; ++i) out[i] = digits[n - 1 - i];
  out[n] = '\0';
  return n;
}

uint8_t format_fixed(char* out, int32_t value, uint8_t decimals) {
  uint8_t n = 0;
  uint32_t magnitude = static_cast<uint32_t>(value);
  if (value < 0) {
    out[n++] = '-';
    magnitude = 0u - magnitude;
  }
  uint32_t scale = 1;
  for (uint8_t i = 0; i < decimals; ++i) scale *= 10;
  n = static_cast<uint8_t>(n + format_uint(out + n, magnitude / scale));
  if (decimals > 0) {
    out[n++] = '.';
    uint32_t fraction = magnitude % scale;
    for (uint8_t i = decimals; i > 0; --i) {
      scale /= 10;
      out[n++] = static_cast<char>('0' + fraction / scale);
      fraction %= scale;
    }
    out[n] = '\0';
  }
  return n;
}

void LineWriter::put(const char* data, uint8_t length) {
  for (uint8_t i = 0; i < length; ++i) crc_ = crc16_update(crc_, static_cast<uint8_t>(data[i]));
  sink_.write(data, length);
}

void LineWriter::put_text(const char* text) { put(text, static_cast<uint8_t>(strlen(text))); }

void LineWriter::begin(uint16_t seq, const char* type) {
  crc_ = CRC16_INIT;
  char number[NUMBER_CHARS];
  put(number, format_uint(number, seq));
  arg(type);
}

void LineWriter::arg(const char* text) {
  put(" ", 1);
  put_text(text);
}

void LineWriter::arg_int(int32_t value) {
  char number[NUMBER_CHARS];
  format_fixed(number, value, 0);
  arg(number);
}

void LineWriter::key_text(const char* key, const char* text) {
  put(" ", 1);
  put_text(key);
  put("=", 1);
  put_text(text);
}

void LineWriter::key_int(const char* key, int32_t value) {
  char number[NUMBER_CHARS];
  format_fixed(number, value, 0);
  key_text(key, number);
}

void LineWriter::key_uint(const char* key, uint32_t value) {
  char number[NUMBER_CHARS];
  format_uint(number, value);
  key_text(key, number);
}

void LineWriter::key_fixed(const char* key, int16_t value, uint8_t decimals) {
  if (value == SENSOR_NAN) {
    key_text(key, "nan");
    return;
  }
  char number[NUMBER_CHARS];
  format_fixed(number, value, decimals);
  key_text(key, number);
}

void LineWriter::end() {
  static const char HEX[] = "0123456789ABCDEF";
  char tail[7] = {'*', HEX[(crc_ >> 12) & 0xF], HEX[(crc_ >> 8) & 0xF], HEX[(crc_ >> 4) & 0xF],
                  HEX[crc_ & 0xF], '\n', '\0'};
  sink_.write(tail, 6);
}

}  // namespace vergecal
