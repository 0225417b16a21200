// vergecal rig controller for an Arduino Nano (ATmega328P, 16 MHz).
//
// Drives the two verge steppers, reads three LM35, the supply divider and a DHT11, pulls the
// power-off line, and speaks the serial protocol of hw/protocol/PROTOCOL.md at 115200 baud. All of
// the protocol and the state machine are in controller.cpp (plain C++, tested on the host); this
// file only implements the Hal with Arduino calls. Pins: pins.h. Build: hw/firmware/Makefile.
#include "controller.h"
#include "pins.h"
#include "sensors.h"

namespace {

const uint32_t DHT11_TIMEOUT_US = 120;   // longest level the DHT11 holds is about 80 us
const int32_t DHT11_ONE_US = 45;         // a high bit level: 26-28 us for 0, 70 us for 1

// Microseconds until `pin` leaves `level`, or -1 after timeout_us. Interrupts stay on (serial
// reception and millis() must not stop); their few microseconds do not blur 28 us against 70 us.
int32_t level_time_us(uint8_t pin, uint8_t level, uint32_t timeout_us) {
  const uint32_t start = micros();
  while (digitalRead(pin) == level) {
    const uint32_t elapsed = micros() - start;
    if (elapsed > timeout_us) return -1;
  }
  return static_cast<int32_t>(micros() - start);
}

class ArduinoHal : public vergecal::Hal {
 public:
  uint32_t millis() override { return ::millis(); }
  uint32_t micros() override { return ::micros(); }

  void set_enable(uint8_t axis, bool enabled) override {
    digitalWrite(pins::ENABLE[axis], enabled ? LOW : HIGH);
  }
  void set_direction(uint8_t axis, bool outward) override {
    digitalWrite(pins::DIR[axis], outward ? HIGH : LOW);
  }
  void step_pulse(uint8_t axis) override {
    digitalWrite(pins::STEP[axis], HIGH);
    delayMicroseconds(3);  // A4988 needs 1 us, DRV8825 1.9 us
    digitalWrite(pins::STEP[axis], LOW);
  }

  int16_t read_temperature_dc(uint8_t sensor) override {
    return vergecal::lm35_dc(settled_read(pins::TEMPERATURE[sensor]));
  }
  int16_t read_supply_cv() override { return vergecal::supply_cv(settled_read(pins::SUPPLY)); }

  void air_start() override {
    pinMode(pins::DHT11_DATA, OUTPUT);
    digitalWrite(pins::DHT11_DATA, LOW);
  }
  vergecal::AirReading air_read() override {
    vergecal::AirReading reading = {vergecal::SENSOR_NAN, vergecal::SENSOR_NAN};
    uint8_t bytes[5] = {0, 0, 0, 0, 0};
    pinMode(pins::DHT11_DATA, INPUT_PULLUP);  // release: the sensor answers in 20-40 us
    if (level_time_us(pins::DHT11_DATA, HIGH, DHT11_TIMEOUT_US) < 0 ||
        level_time_us(pins::DHT11_DATA, LOW, DHT11_TIMEOUT_US) < 0 ||    // 80 us low
        level_time_us(pins::DHT11_DATA, HIGH, DHT11_TIMEOUT_US) < 0) {   // 80 us high
      return reading;
    }
    for (uint8_t bit = 0; bit < 40; ++bit) {
      if (level_time_us(pins::DHT11_DATA, LOW, DHT11_TIMEOUT_US) < 0) return reading;  // 50 us
      const int32_t high_us = level_time_us(pins::DHT11_DATA, HIGH, DHT11_TIMEOUT_US);
      if (high_us < 0) return reading;
      bytes[bit / 8] = static_cast<uint8_t>(bytes[bit / 8] << 1 | (high_us > DHT11_ONE_US));
    }
    if (!vergecal::dht11_decode(bytes, &reading)) {
      reading.air_c = vergecal::SENSOR_NAN;
      reading.rh_pct = vergecal::SENSOR_NAN;
    }
    return reading;
  }

  void set_power_off(bool off) override { digitalWrite(pins::POWER_OFF, off ? HIGH : LOW); }

  void write(const char* data, uint8_t length) override {
    Serial.write(reinterpret_cast<const uint8_t*>(data), length);
  }

 private:
  // The first conversion after switching the multiplexer is unreliable: read twice.
  static uint16_t settled_read(uint8_t pin) {
    analogRead(pin);
    return static_cast<uint16_t>(analogRead(pin));
  }
};

ArduinoHal hal;
vergecal::Controller controller(hal);

}  // namespace

void setup() {
  // Timers 1 and 2 only serve analogWrite (PWM), which the rig does not use: stop them (less
  // current, and far less work for simavr). Timer 0 keeps millis() and micros().
  TCCR1A = 0;
  TCCR1B = 0;
  TCCR2A = 0;
  TCCR2B = 0;
  for (uint8_t axis = 0; axis < 2; ++axis) {
    digitalWrite(pins::ENABLE[axis], HIGH);  // drivers off until the controller starts
    pinMode(pins::ENABLE[axis], OUTPUT);
    pinMode(pins::STEP[axis], OUTPUT);
    pinMode(pins::DIR[axis], OUTPUT);
  }
  digitalWrite(pins::POWER_OFF, LOW);
  pinMode(pins::POWER_OFF, OUTPUT);
  pinMode(pins::DHT11_DATA, INPUT_PULLUP);
  analogReference(INTERNAL);
  analogRead(pins::SUPPLY);  // the first conversion after changing the reference is discarded
  Serial.begin(115200);
  controller.begin();
}

void loop() {
  while (Serial.available() > 0) controller.receive(static_cast<uint8_t>(Serial.read()));
  controller.poll();
}
