// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor): the line checksum.
#ifndef VERGECAL_CRC16_H
#define VERGECAL_CRC16_H

#include <stddef.h>
#include <stdint.h>

namespace vergecal {

constexpr uint16_t CRC16_INIT = 0xFFFF;

// The CRC after one more byte.
uint16_t crc16_update(uint16_t crc, uint8_t byte);

// The CRC of `length` bytes.
uint16_t crc16(const char* data, size_t length);

}  // namespace vergecal

#endif  // VERGECAL_CRC16_H
