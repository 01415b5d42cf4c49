#pragma once
#include <stdint.h>

class HarnessWire {  // an MPU-6050 lying flat: 0 g, 0 g, +1 g
 public:
  void begin() {}
  void setClock(long) {}
  void setWireTimeout(long, bool) {}
  void beginTransmission(uint8_t) { index = 0; }
  void write(uint8_t) {}
  uint8_t endTransmission(bool = true) { return 0; }
  uint8_t requestFrom(uint8_t, int count) { index = 0; return count; }
  int read() {
    static const uint8_t accel[6] = {0, 0, 0, 0, 0x40, 0x00};
    return accel[index++ % 6];
  }

 private:
  int index = 0;
};
extern HarnessWire Wire;
