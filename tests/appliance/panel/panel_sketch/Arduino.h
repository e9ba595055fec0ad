// A host stand-in for the few Arduino calls deploy/panel/molt_panel uses, so the sketch's logic
// can be compiled with g++ and driven by tests/appliance/test_panel_sketch.py.
#ifndef MOLT_HOST_ARDUINO_H
#define MOLT_HOST_ARDUINO_H
#include <stdint.h>
#include <stddef.h>

#define HIGH 1
#define LOW 0
#define INPUT 0
#define OUTPUT 1
#define INPUT_PULLUP 2

unsigned long millis();
void pinMode(uint8_t pin, uint8_t mode);
int digitalRead(uint8_t pin);
void analogWrite(uint8_t pin, int value);

class HostSerial {
 public:
  void begin(unsigned long baud);
  int available();
  int read();
  size_t print(const char *text);
  explicit operator bool() const { return true; }
};

extern HostSerial Serial;
#endif
