// Host stand-in for the Arduino core, just enough to run the rig sketch in a test harness.
#pragma once
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define HIGH 1
#define LOW 0
#define INPUT 0
#define OUTPUT 1
#define A0 14
#define A1 15
#define A2 16
#define A3 17
#define A4 18
#define A5 19
#define A6 20
#define A7 21

extern uint8_t MCUSR;
unsigned long millis();
void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);
int analogRead(uint8_t pin);

class HarnessSerial {
 public:
  void begin(long baud);
  int available();
  int read();
  size_t write(const uint8_t *data, size_t length);
  size_t print(const char *text);
};
extern HarnessSerial Serial;
