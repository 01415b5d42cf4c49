#pragma once
#include <stdint.h>
#include <string.h>

struct HarnessEeprom {
  uint8_t bytes[64] = {0};
  template <typename T> void get(int address, T &value) { memcpy(&value, bytes + address, sizeof value); }
  template <typename T> void put(int address, const T &value) { memcpy(bytes + address, &value, sizeof value); }
};
extern HarnessEeprom EEPROM;
