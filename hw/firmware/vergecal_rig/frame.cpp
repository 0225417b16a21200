#include "frame.h"

#include "crc16.h"

namespace vergecal {

namespace {

bool is_upper(char c) { return c >= 'A' && c <= 'Z'; }
bool is_digit(char c) { return c >= '0' && c <= '9'; }
bool is_arg_char(char c) {
  return is_upper(c) || (c >= 'a' && c <= 'z') || is_digit(c) || c == '_' || c == '.' ||
         c == '=' || c == '+' || c == '-';
}

int hex_value(char c) {
  if (is_digit(c)) return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;  // lower-case hex is not allowed
}

bool is_type(const Token& t) {
  if (t.length < 2 || t.length > MAX_TYPE_CHARS) return false;
  for (uint8_t i = 0; i < t.length; ++i) {
    if (!is_upper(t.text[i])) return false;
  }
  return true;
}

bool is_arg(const Token& t) {
  if (t.length < 1 || t.length > MAX_ARG_CHARS) return false;
  for (uint8_t i = 0; i < t.length; ++i) {
    if (!is_arg_char(t.text[i])) return false;
  }
  return true;
}

// Parse 1..5 decimal digits below 65536.
bool parse_seq(const Token& t, uint16_t* seq) {
  if (t.length < 1 || t.length > 5) return false;
  uint32_t value = 0;
  for (uint8_t i = 0; i < t.length; ++i) {
    if (!is_digit(t.text[i])) return false;
    value = value * 10 + static_cast<uint32_t>(t.text[i] - '0');
  }
  if (value > 0xFFFF) return false;
  *seq = static_cast<uint16_t>(value);
  return true;
}

// The part of the body (its first `body` bytes) that starts at *start, up to the next space or
// the end; *start moves past it. False when the body is used up.
bool next_part(const char* line, size_t body, size_t* start, Token* part) {
  if (*start > body) return false;
  size_t end = *start;
  while (end < body && line[end] != ' ') ++end;
  part->text = line + *start;
  part->length = static_cast<uint8_t>(end - *start);
  *start = end + 1;
  return true;
}

}  // namespace

const char* frame_status_name(FrameStatus status) {
  switch (status) {
    case FrameStatus::OK: return "ok";
    case FrameStatus::EMPTY: return "empty";
    case FrameStatus::TOO_LONG: return "too_long";
    case FrameStatus::BAD_CHAR: return "bad_char";
    case FrameStatus::NO_CRC: return "no_crc";
    case FrameStatus::BAD_CRC: return "bad_crc";
    case FrameStatus::BAD_SEQ: return "bad_seq";
    case FrameStatus::BAD_TYPE: return "bad_type";
    case FrameStatus::BAD_ARG: return "bad_arg";
    case FrameStatus::TOO_MANY_ARGS: return "too_many_args";
  }
  return "?";
}

bool Token::equals(const char* word) const {
  uint8_t i = 0;
  for (; i < length; ++i) {
    if (word[i] != text[i]) return false;  // also stops at the word's NUL
  }
  return word[i] == '\0';
}

FrameStatus decode_frame(const char* line, size_t length, Frame* frame) {
  if (length > 0 && line[length - 1] == '\r') --length;
  if (length == 0) return FrameStatus::EMPTY;
  if (length + 1 > MAX_LINE_BYTES) return FrameStatus::TOO_LONG;
  for (size_t i = 0; i < length; ++i) {
    const uint8_t b = static_cast<uint8_t>(line[i]);
    if (b < 0x20 || b > 0x7E) return FrameStatus::BAD_CHAR;
  }
  // The CRC: exactly four upper-case hex digits after the last '*'.
  size_t star = length;
  while (star > 0 && line[star - 1] != '*') --star;
  if (star == 0 || length - star != 4) return FrameStatus::NO_CRC;
  const size_t body = star - 1;  // bytes before '*'
  uint16_t crc = 0;
  for (size_t i = star; i < length; ++i) {
    const int v = hex_value(line[i]);
    if (v < 0) return FrameStatus::NO_CRC;
    crc = static_cast<uint16_t>((crc << 4) | v);
  }
  if (crc != crc16(line, body)) return FrameStatus::BAD_CRC;

  // The parts of the body, split at single spaces (empty parts are kept, and are invalid), in
  // the protocol's order: seq, type, every argument, and only then their count.
  size_t next = 0;
  Token part;
  next_part(line, body, &next, &part);  // a body always has a first part, maybe empty
  if (!parse_seq(part, &frame->seq)) return FrameStatus::BAD_SEQ;
  if (!next_part(line, body, &next, &frame->type) || !is_type(frame->type)) {
    return FrameStatus::BAD_TYPE;
  }
  uint8_t argc = 0;  // a line of at most 160 bytes has fewer than 80 parts
  while (next_part(line, body, &next, &part)) {
    if (!is_arg(part)) return FrameStatus::BAD_ARG;
    if (argc < MAX_ARGS) frame->args[argc] = part;
    ++argc;
  }
  if (argc > MAX_ARGS) return FrameStatus::TOO_MANY_ARGS;
  frame->argc = argc;
  return FrameStatus::OK;
}

bool parse_int16(const Token& token, int16_t* value) {
  uint8_t i = 0;
  bool negative = false;
  if (token.length > 0 && (token.text[0] == '+' || token.text[0] == '-')) {
    negative = token.text[0] == '-';
    i = 1;
  }
  if (i == token.length) return false;
  int32_t magnitude = 0;
  for (; i < token.length; ++i) {
    if (!is_digit(token.text[i])) return false;
    magnitude = magnitude * 10 + (token.text[i] - '0');
    if (magnitude > 32768) return false;
  }
  const int32_t signed_value = negative ? -magnitude : magnitude;
  if (signed_value > 32767) return false;
  *value = static_cast<int16_t>(signed_value);
  return true;
}

bool LineBuffer::push(uint8_t byte) {
  if (complete_) {  // the previous call completed a line: start the next one
    length_ = 0;
    overflowed_ = false;
    complete_ = false;
  }
  if (byte == '\n') {
    complete_ = true;
    return true;
  }
  if (length_ < MAX_LINE_BYTES) {
    buffer_[length_++] = static_cast<char>(byte);
  } else {
    overflowed_ = true;
  }
  return false;
}

}  // namespace vergecal
