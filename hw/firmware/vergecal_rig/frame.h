// Parsing received lines: the line buffer and the decoder of hw/protocol/PROTOCOL.md.
//
// The decoder checks a line in the protocol's order (empty, too_long, bad_char, no_crc, bad_crc,
// bad_seq, bad_type, bad_arg, too_many_args) and does not modify it: tokens point into the line.
#ifndef VERGECAL_FRAME_H
#define VERGECAL_FRAME_H

#include <stddef.h>
#include <stdint.h>

namespace vergecal {

constexpr uint8_t MAX_LINE_BYTES = 160;  // longest line, '\n' included
constexpr uint8_t MAX_ARGS = 16;
constexpr uint8_t MAX_ARG_CHARS = 16;
constexpr uint8_t MAX_TYPE_CHARS = 8;

enum class FrameStatus : uint8_t {
  OK = 0,
  EMPTY,
  TOO_LONG,
  BAD_CHAR,
  NO_CRC,
  BAD_CRC,
  BAD_SEQ,
  BAD_TYPE,
  BAD_ARG,
  TOO_MANY_ARGS,
};

// The reason name used by PROTOCOL.md and vectors.txt ("ok" for OK).
const char* frame_status_name(FrameStatus status);

// A piece of a line: `length` characters from `text` (not NUL-terminated).
struct Token {
  const char* text;
  uint8_t length;

  bool equals(const char* word) const;  // the whole token equals the NUL-terminated word
};

struct Frame {
  uint16_t seq;
  Token type;
  uint8_t argc;
  Token args[MAX_ARGS];
};

// Check and parse one line given without its '\n' (a trailing '\r' is ignored).
FrameStatus decode_frame(const char* line, size_t length, Frame* frame);

// Parse a protocol number: decimal -32768..32767 with an optional sign. False if it is not one.
bool parse_int16(const Token& token, int16_t* value);

// Collects received bytes into lines of at most MAX_LINE_BYTES, '\n' included. A longer line is
// discarded up to its '\n' and reported as overflowed (a too_long bad line).
class LineBuffer {
 public:
  // Add one byte; true when it completed a line (then line()/length()/overflowed() describe it
  // until the next push).
  bool push(uint8_t byte);
  const char* line() const { return buffer_; }
  uint8_t length() const { return length_; }  // without the '\n'
  bool overflowed() const { return overflowed_; }

 private:
  char buffer_[MAX_LINE_BYTES];  // the line without '\n' (a '\r' may be its last byte)
  uint8_t length_ = 0;
  bool overflowed_ = false;
  bool complete_ = false;
};

}  // namespace vergecal

#endif  // VERGECAL_FRAME_H
