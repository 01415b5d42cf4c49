// Runs the rig sketch on the host. Script on stdin, one directive per line:
//   $...        a line for the device's serial input
//   @run MS     run loop() once per simulated millisecond for MS ms
//   @adc PIN V  set an analog input
//   @pins       print "#pins <inlets> <exhausts> <pump> t=<ms>" (the '#' line is not a frame)
// Device serial output goes to stdout.
#include <Arduino.h>
#include <EEPROM.h>
#include <Wire.h>

#include <string>
#include <iostream>

void setup();
void loop();

uint8_t MCUSR = 0;
HarnessSerial Serial;
HarnessEeprom EEPROM;
HarnessWire Wire;

static unsigned long now_ms = 0;
static uint8_t pin_state[32];
static int adc_value[32];
static std::string rx;

unsigned long millis() { return now_ms; }
void pinMode(uint8_t, uint8_t) {}
void digitalWrite(uint8_t pin, uint8_t value) { pin_state[pin] = value; }
int analogRead(uint8_t pin) { return adc_value[pin]; }
void HarnessSerial::begin(long) {}
int HarnessSerial::available() { return (int)rx.size(); }
int HarnessSerial::read() {
  int c = (unsigned char)rx[0];
  rx.erase(0, 1);
  return c;
}
size_t HarnessSerial::write(const uint8_t *data, size_t length) {
  fwrite(data, 1, length, stdout);
  return length;
}
size_t HarnessSerial::print(const char *text) { return write((const uint8_t *)text, strlen(text)); }

int main() {
  for (int pin = 14; pin < 22; pin++) adc_value[pin] = 41;  // 0 kPa on the pressure sensors
  adc_value[17] = adc_value[20] = adc_value[21] = 350;     // flat bend sensors
  setup();
  std::string line;
  while (std::getline(std::cin, line)) {
    if (line.rfind("$", 0) == 0) {
      rx += line + "\n";
    } else if (line.rfind("@run ", 0) == 0) {
      long duration = atol(line.c_str() + 5);
      for (long i = 0; i < duration; i++) {
        now_ms++;
        loop();
      }
    } else if (line.rfind("@adc ", 0) == 0) {
      int pin, value;
      sscanf(line.c_str() + 5, "%d %d", &pin, &value);
      adc_value[pin] = value;
    } else if (line == "@pins") {
      printf("#pins %d%d%d %d%d%d %d t=%lu\n", pin_state[2], pin_state[3], pin_state[4],
             pin_state[5], pin_state[6], pin_state[7], pin_state[9], now_ms);
    }
  }
  return 0;
}
