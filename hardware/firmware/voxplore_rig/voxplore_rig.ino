// voxplore rig firmware: protocol v1 (hardware/PROTOCOL.md) with the safety rules in the device.
//
// Board: Arduino Nano (ATmega328P, 16 MHz): three pressure sensors on A0-A2 (MPX5050-class,
// 0-50 kPa, ratiometric), three bend-sensor dividers on A3, A6, A7, an MPU-6050 on I2C (A4/A5).
// Valves: per chamber a normally-closed inlet and a normally-OPEN exhaust 2/2 valve, each on a
// logic-level MOSFET with a gate pull-down and a flyback diode; so an unpowered or resetting
// board vents every chamber. Pump on a MOSFET. A hardware e-stop cuts the valve/pump rail.
//
// Everything the host must not be trusted with lives here: vent at boot, vent on host silence,
// per-command deadline, pressure limits (CFG cannot raise ABSOLUTE_MAX_DKPA), sensor
// plausibility, e-stop latch, the AVR watchdog. The Python emulator mirrors this file.

#include <Arduino.h>
#include <EEPROM.h>
#include <Wire.h>
#include <avr/wdt.h>
#include <util/crc16.h>

#define PROTOCOL_VERSION 1
#define FIRMWARE_NAME "voxplore-rig"
#define FIRMWARE_VERSION 100
#define N_CHAMBERS 3
#define MAX_LINE 120
#define MAX_FIELDS 8
#define ABSOLUTE_MAX_DKPA 450
#define ADC_IMPLAUSIBLE_LOW 2
#define ADC_IMPLAUSIBLE_HIGH 1021
#define PRESSURE_ADC_ZERO 41L
#define PRESSURE_ADC_SPAN 921L
#define PRESSURE_FULL_SCALE_DKPA 500L
#define MPU_ADDRESS 0x68

static const uint8_t INLET_PIN[N_CHAMBERS] = {2, 3, 4};
static const uint8_t EXHAUST_PIN[N_CHAMBERS] = {5, 6, 7};  // energised = exhaust closed
static const uint8_t PUMP_PIN = 9;
static const uint8_t PRESSURE_PIN[N_CHAMBERS] = {A0, A1, A2};
static const uint8_t BEND_PIN[N_CHAMBERS] = {A3, A6, A7};

enum Action : char { INFLATE = 'I', DEFLATE = 'D', HOLD = 'H' };

enum Flag : uint8_t {
  FLAG_WDOG = 1,
  FLAG_OVERP = 2,
  FLAG_ESTOP = 4,
  FLAG_SENSOR_FAULT = 8,
  FLAG_ARMED = 16,
  FLAG_PUMP = 32,
};

// -- state ------------------------------------------------------------------------------------

static char action[N_CHAMBERS];
static bool configured = false;
static bool armed = false;
static bool estop_latched = false;
static bool sensor_fault = false;
static uint8_t sticky_flags = 0;  // WDOG, OVERP: cleared by the next applied CMD
static uint8_t rate_hz = 50;
static uint16_t watchdog_ms = 1000;
static int16_t max_dkpa[N_CHAMBERS];
static bool deadline_active = false;
static unsigned long deadline_start_ms = 0;
static unsigned long deadline_ms = 0;
static unsigned long last_rx_ms = 0;
static bool watchdog_fired = false;
static bool have_last_seq = false;
static uint16_t last_seq = 0;
static unsigned long next_sample_ms = 0;
static uint16_t sample_seq = 0;
static uint32_t boot_id = 1;
static int16_t accel_mg[3];
static int pressure_adc[N_CHAMBERS];

static char rx_line[MAX_LINE + 1];
static uint8_t rx_length = 0;
static bool rx_discarding = false;

// -- valves -----------------------------------------------------------------------------------

static void apply_valves() {
  bool pump = false;
  for (uint8_t i = 0; i < N_CHAMBERS; i++) {
    digitalWrite(INLET_PIN[i], action[i] == INFLATE ? HIGH : LOW);
    digitalWrite(EXHAUST_PIN[i], action[i] == DEFLATE ? LOW : HIGH);
    pump = pump || action[i] == INFLATE;
  }
  digitalWrite(PUMP_PIN, pump ? HIGH : LOW);  // the pump runs only while a chamber inflates
}

static void vent_all() {
  for (uint8_t i = 0; i < N_CHAMBERS; i++) action[i] = DEFLATE;
  deadline_active = false;
  apply_valves();
}

static uint8_t valve_bits() {
  uint8_t bits = 0;
  for (uint8_t i = 0; i < N_CHAMBERS; i++) {
    if (action[i] == INFLATE) bits |= 1 << (2 * i);
    if (action[i] == DEFLATE) bits |= 1 << (2 * i + 1);
  }
  return bits;
}

static uint8_t flags() {
  uint8_t result = sticky_flags;
  if (estop_latched) result |= FLAG_ESTOP;
  if (sensor_fault) result |= FLAG_SENSOR_FAULT;
  if (armed) result |= FLAG_ARMED;
  for (uint8_t i = 0; i < N_CHAMBERS; i++)
    if (action[i] == INFLATE) result |= FLAG_PUMP;
  return result;
}

// -- output: "$BODY*CRC\n" --------------------------------------------------------------------

static char tx_line[MAX_LINE + 1];
static uint8_t tx_length = 0;

static void begin_line(const char *type) {
  tx_length = 0;
  tx_line[tx_length++] = '$';
  for (const char *c = type; *c && tx_length < MAX_LINE - 6; c++) tx_line[tx_length++] = *c;
}

static void add_text(const char *text) {
  if (tx_length < MAX_LINE - 6) tx_line[tx_length++] = ',';
  for (const char *c = text; *c && tx_length < MAX_LINE - 6; c++) tx_line[tx_length++] = *c;
}

static void add_int(long value) {
  char digits[12];
  snprintf(digits, sizeof digits, "%ld", value);
  add_text(digits);
}

static void add_uint(unsigned long value) {
  char digits[12];
  snprintf(digits, sizeof digits, "%lu", value);
  add_text(digits);
}

static uint16_t crc16(const char *data, uint8_t length) {
  uint16_t crc = 0xFFFF;  // CRC-16/CCITT-FALSE: xmodem polynomial, seeded with 0xFFFF
  for (uint8_t i = 0; i < length; i++) crc = _crc_xmodem_update(crc, (uint8_t)data[i]);
  return crc;
}

static void end_line() {
  uint16_t crc = crc16(tx_line + 1, tx_length - 1);
  snprintf(tx_line + tx_length, sizeof tx_line - tx_length, "*%04X\n", crc);
  Serial.write((const uint8_t *)tx_line, strlen(tx_line));
}

static void send_event(const char *code, uint8_t detail) {
  begin_line("EV");
  add_text(code);
  add_uint(detail);
  end_line();
}

static void send_ack(const char *ref, uint16_t seq) {
  begin_line("ACK");
  add_text(ref);
  add_uint(seq);
  end_line();
}

static void send_nak(const char *ref, uint16_t seq, const char *code) {
  begin_line("NAK");
  add_text(ref);
  add_uint(seq);
  add_text(code);
  end_line();
}

// -- input: strict parsing --------------------------------------------------------------------

static int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;  // lower case is not allowed
}

// Decimal integer without '+', leading zeros or spaces, within [low, high].
static bool parse_long(const char *text, long low, long high, long *value) {
  const char *c = text;
  bool negative = *c == '-';
  if (negative) c++;
  if (*c < '0' || *c > '9' || (c[0] == '0' && c[1] != '\0')) return false;
  long result = 0;
  for (uint8_t n = 0; *c; c++, n++) {
    if (*c < '0' || *c > '9' || n >= 10) return false;
    result = result * 10 + (*c - '0');
  }
  if (negative) result = -result;
  if (result < low || result > high) return false;
  *value = result;
  return true;
}

// Splits "$BODY*CRC" in place into fields; returns the field count, or -1 for a bad frame.
static int split_frame(char *line, uint8_t length, char **fields) {
  if (length < 7 || line[0] != '$' || line[length - 5] != '*') return -1;
  uint16_t expected = 0;
  for (uint8_t i = length - 4; i < length; i++) {
    int digit = hex_digit(line[i]);
    if (digit < 0) return -1;
    expected = (expected << 4) | digit;
  }
  if (crc16(line + 1, length - 6) != expected) return -1;
  line[length - 5] = '\0';
  int count = 0;
  char *field = line + 1;
  for (char *c = line + 1;; c++) {
    if (*c == ',' || *c == '\0') {
      if (count == MAX_FIELDS) return -1;
      bool last = *c == '\0';
      *c = '\0';
      fields[count++] = field;
      field = c + 1;
      if (last) break;
    }
  }
  return count;
}

// -- message handlers: each returns false for invalid fields (a bad frame) ------------------

static bool handle_hello(char **f, int n) {
  long proto, nonce;
  if (n != 3 || !parse_long(f[1], 1, 99, &proto) || !parse_long(f[2], 0, 65535, &nonce))
    return false;
  vent_all();
  armed = false;
  configured = false;
  have_last_seq = false;
  begin_line("HI");
  add_uint(PROTOCOL_VERSION);
  add_text(FIRMWARE_NAME);
  add_uint(FIRMWARE_VERSION);
  add_uint(boot_id);
  add_uint(N_CHAMBERS);
  add_uint(nonce);
  end_line();
  return true;
}

static bool handle_cfg(char **f, int n, unsigned long now) {
  long rate, wdog, limit[4];
  int chambers = n - 3;
  if (chambers < 1 || chambers > 4) return false;
  if (!parse_long(f[1], 10, 100, &rate) || !parse_long(f[2], 300, 5000, &wdog)) return false;
  for (int i = 0; i < chambers; i++)
    if (!parse_long(f[3 + i], 1, 9999, &limit[i])) return false;
  if (chambers != N_CHAMBERS) {
    send_nak("CFG", 0, "CHAMBERS");
    return true;
  }
  for (uint8_t i = 0; i < N_CHAMBERS; i++) {
    if (limit[i] > ABSOLUTE_MAX_DKPA) {
      send_nak("CFG", 0, "RANGE");
      return true;
    }
  }
  for (uint8_t i = 0; i < N_CHAMBERS; i++) max_dkpa[i] = limit[i];
  rate_hz = rate;
  watchdog_ms = wdog;
  configured = true;
  next_sample_ms = now;
  send_ack("CFG", 0);
  return true;
}

static bool plausible(int adc) { return adc > ADC_IMPLAUSIBLE_LOW && adc < ADC_IMPLAUSIBLE_HIGH; }

static const char *arm_refusal() {
  if (!configured) return "NOCFG";
  for (uint8_t i = 0; i < N_CHAMBERS; i++)
    if (!plausible(pressure_adc[i])) return "FAULT";
  return NULL;
}

static bool handle_arm(int n) {
  if (n != 1) return false;
  const char *refusal = arm_refusal();
  if (refusal) {
    send_nak("ARM", 0, refusal);
    return true;
  }
  estop_latched = false;
  sensor_fault = false;
  armed = true;
  have_last_seq = false;
  send_ack("ARM", 0);
  return true;
}

static const char *command_refusal(uint8_t chambers) {
  if (!configured) return "NOCFG";
  if (estop_latched) return "ESTOP";
  if (sensor_fault) return "FAULT";
  if (!armed) return "NOTARMED";
  if (chambers != N_CHAMBERS) return "CHAMBERS";
  return NULL;
}

static bool handle_cmd(char **f, int n, unsigned long now) {
  long seq, duration;
  if (n != 4 || !parse_long(f[1], 0, 65535, &seq) || !parse_long(f[3], 1, 10000, &duration))
    return false;
  uint8_t letters = strlen(f[2]);
  if (letters < 1 || letters > 4) return false;
  for (uint8_t i = 0; i < letters; i++)
    if (f[2][i] != INFLATE && f[2][i] != DEFLATE && f[2][i] != HOLD) return false;
  const char *refusal = command_refusal(letters);
  if (refusal) {
    send_nak("CMD", seq, refusal);
    return true;
  }
  if (!have_last_seq || seq != last_seq) {  // a repeated seq is a resend: ACK only
    have_last_seq = true;
    last_seq = seq;
    for (uint8_t i = 0; i < N_CHAMBERS; i++) action[i] = f[2][i];
    deadline_active = true;
    deadline_start_ms = now;
    deadline_ms = duration;
    sticky_flags &= ~(FLAG_WDOG | FLAG_OVERP);
    watchdog_fired = false;
    apply_valves();
  }
  send_ack("CMD", seq);
  return true;
}

static bool handle_ping(char **f, int n, unsigned long now) {
  long seq;
  if (n != 2 || !parse_long(f[1], 0, 65535, &seq)) return false;
  begin_line("PONG");
  add_uint(seq);
  add_uint(now);
  end_line();
  return true;
}

static bool handle_stop(int n) {
  if (n != 1) return false;
  vent_all();
  armed = false;
  estop_latched = true;
  send_ack("STOP", 0);
  send_event("ESTOP", 0);
  return true;
}

static bool dispatch(char **f, int n, unsigned long now) {
  if (!strcmp(f[0], "HELLO")) return handle_hello(f, n);
  if (!strcmp(f[0], "CFG")) return handle_cfg(f, n, now);
  if (!strcmp(f[0], "ARM")) return handle_arm(n);
  if (!strcmp(f[0], "CMD")) return handle_cmd(f, n, now);
  if (!strcmp(f[0], "PING")) return handle_ping(f, n, now);
  if (!strcmp(f[0], "STOP")) return handle_stop(n);
  return false;  // unknown type, or a device message echoed back
}

static void handle_line(char *line, uint8_t length, unsigned long now) {
  char *f[MAX_FIELDS];
  int n = split_frame(line, length, f);
  if (n >= 1 && dispatch(f, n, now)) last_rx_ms = now;  // only valid messages feed the watchdog
}

static void read_serial(unsigned long now) {
  while (Serial.available() > 0) {
    char c = Serial.read();
    if (c == '\n') {
      if (!rx_discarding) {
        uint8_t length = rx_length;
        if (length > 0 && rx_line[length - 1] == '\r') length--;
        rx_line[length] = '\0';
        handle_line(rx_line, length, now);
      }
      rx_length = 0;
      rx_discarding = false;
    } else if (!rx_discarding) {
      if (rx_length >= MAX_LINE - 1) {  // with its newline it would exceed MAX_LINE
        rx_discarding = true;
      } else {
        rx_line[rx_length++] = c;
      }
    }
  }
}

// -- sensors and safety -----------------------------------------------------------------------

static long pressure_dkpa(int adc) {
  return (adc - PRESSURE_ADC_ZERO) * PRESSURE_FULL_SCALE_DKPA / PRESSURE_ADC_SPAN;
}

static void read_pressures() {
  for (uint8_t i = 0; i < N_CHAMBERS; i++) pressure_adc[i] = analogRead(PRESSURE_PIN[i]);
}

static void read_accel() {
  Wire.beginTransmission(MPU_ADDRESS);
  Wire.write(0x3B);  // ACCEL_XOUT_H
  if (Wire.endTransmission(false) != 0 || Wire.requestFrom(MPU_ADDRESS, 6) != 6) return;
  for (uint8_t axis = 0; axis < 3; axis++) {
    int16_t raw = (int16_t)((Wire.read() << 8) | Wire.read());
    accel_mg[axis] = (int16_t)((long)raw * 1000 / 16384);  // +-2 g range
  }
}

static void check_sensors() {
  for (uint8_t i = 0; i < N_CHAMBERS; i++) {
    if (!plausible(pressure_adc[i]) && !sensor_fault) {
      sensor_fault = true;
      vent_all();
      send_event("SENSOR_FAULT", i + 1);
      return;
    }
  }
}

static void check_pressure_limits() {
  for (uint8_t i = 0; i < N_CHAMBERS; i++) {
    long limit = ABSOLUTE_MAX_DKPA;
    if (configured && max_dkpa[i] < limit) limit = max_dkpa[i];
    if (pressure_dkpa(pressure_adc[i]) > limit && action[i] != DEFLATE) {
      action[i] = DEFLATE;
      apply_valves();
      sticky_flags |= FLAG_OVERP;
      send_event("OVERP", i + 1);
    }
  }
}

static void check_watchdog(unsigned long now) {
  if (!configured || watchdog_fired || now - last_rx_ms <= watchdog_ms) return;
  watchdog_fired = true;
  vent_all();
  sticky_flags |= FLAG_WDOG;
  send_event("WDOG_VENT", 0);
}

static void check_deadline(unsigned long now) {
  if (!deadline_active || now - deadline_start_ms < deadline_ms) return;
  deadline_active = false;
  bool venting = true;
  for (uint8_t i = 0; i < N_CHAMBERS; i++) venting = venting && action[i] == DEFLATE;
  if (venting) return;
  vent_all();
  send_event("DUR_EXPIRED", 0);
}

static void stream(unsigned long now) {
  if (!configured || (long)(now - next_sample_ms) < 0) return;
  next_sample_ms += 1000 / rate_hz;
  if ((long)(now - next_sample_ms) > 0) next_sample_ms = now;  // fell behind: do not burst
  begin_line("S");
  add_uint(sample_seq++);
  add_uint(now);
  for (uint8_t axis = 0; axis < 3; axis++) add_int(accel_mg[axis]);
  for (uint8_t i = 0; i < N_CHAMBERS; i++) add_uint(analogRead(BEND_PIN[i]));
  for (uint8_t i = 0; i < N_CHAMBERS; i++) add_int(pressure_dkpa(pressure_adc[i]));
  add_uint(valve_bits());
  add_uint(flags());
  end_line();
}

static uint32_t new_boot_id() {
  uint32_t counter;
  EEPROM.get(0, counter);
  counter++;
  EEPROM.put(0, counter);
  uint32_t noise = 0;
  for (uint8_t i = 0; i < 32; i++) noise = (noise << 1) ^ (analogRead(BEND_PIN[i % 3]) & 1);
  uint32_t id = (counter * 2654435761UL) ^ noise;
  return id == 0 ? 1 : id;
}

// -- Arduino entry points ---------------------------------------------------------------------

void setup() {
  MCUSR = 0;
  wdt_disable();  // a watchdog reset leaves it running; the bootloader must not loop
  for (uint8_t i = 0; i < N_CHAMBERS; i++) {  // safe state before anything else: vent
    pinMode(INLET_PIN[i], OUTPUT);
    pinMode(EXHAUST_PIN[i], OUTPUT);
  }
  pinMode(PUMP_PIN, OUTPUT);
  vent_all();
  for (uint8_t i = 0; i < N_CHAMBERS; i++) max_dkpa[i] = ABSOLUTE_MAX_DKPA;
  Wire.begin();
  Wire.setClock(400000);
  Wire.setWireTimeout(3000, true);  // a stuck I2C bus must not stall the safety loop
  Wire.beginTransmission(MPU_ADDRESS);
  Wire.write(0x6B);  // PWR_MGMT_1: wake up
  Wire.write(0);
  Wire.endTransmission();
  read_pressures();
  boot_id = new_boot_id();
  Serial.begin(115200);
  Serial.print("voxplore-rig booting\r\n");
  send_event("BOOT", 0);
  wdt_enable(WDTO_500MS);
}

void loop() {
  wdt_reset();  // only a loop that runs gets here
  unsigned long now = millis();
  read_pressures();  // before the input, so that ARM judges fresh readings
  read_accel();
  read_serial(now);
  check_sensors();
  check_pressure_limits();
  check_watchdog(now);
  check_deadline(now);
  stream(now);
}
