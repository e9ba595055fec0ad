// Drives the sketch from a script on stdin; prints what it sends and what the LED shows.
//   rx TEXT      the box sends TEXT + "\n"        rxhex HEX   the box sends raw bytes
//   wait MS      run loop() for MS milliseconds   led         print "LED r g b"
//   press PIN / release PIN                       a button to GND / released
// Output: "TX <line>" for every line the sketch sends, "LED r g b" for each led query.
#include <Arduino.h>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <iostream>
#include <string>

void setup();
void loop();

static unsigned long now_ms = 0;
static int pins_in[64];
static int pwm[64];
static std::deque<unsigned char> rx;
static std::string tx;
HostSerial Serial;

unsigned long millis() { return now_ms; }
void pinMode(uint8_t pin, uint8_t mode) { if (mode == INPUT_PULLUP) pins_in[pin] = HIGH; }
int digitalRead(uint8_t pin) { return pins_in[pin]; }
void analogWrite(uint8_t pin, int value) { pwm[pin] = value; }
void HostSerial::begin(unsigned long) {}
int HostSerial::available() { return (int)rx.size(); }
int HostSerial::read() {
  if (rx.empty()) return -1;
  int c = rx.front();
  rx.pop_front();
  return c;
}
size_t HostSerial::print(const char *text) {
  for (const char *p = text; *p; ++p) {
    if (*p == '\n') { std::printf("TX %s\n", tx.c_str()); tx.clear(); }
    else tx.push_back(*p);
  }
  return std::strlen(text);
}

int main(int argc, char **argv) {
  if (argc != 4) { std::fprintf(stderr, "usage: host R G B (LED pins)\n"); return 2; }
  int r = std::atoi(argv[1]), g = std::atoi(argv[2]), b = std::atoi(argv[3]);
  for (int i = 0; i < 64; ++i) pins_in[i] = HIGH;
  now_ms = 1000;
  setup();
  std::string cmd;
  while (std::cin >> cmd) {
    std::string rest;
    std::getline(std::cin, rest);
    if (!rest.empty() && rest[0] == ' ') rest.erase(0, 1);
    if (cmd == "rx") { for (char c : rest) rx.push_back((unsigned char)c); rx.push_back('\n'); }
    else if (cmd == "rxhex") { for (size_t i = 0; i + 1 < rest.size(); i += 2) rx.push_back((unsigned char)std::strtol(rest.substr(i, 2).c_str(), nullptr, 16)); }
    else if (cmd == "wait") { long ms = std::atol(rest.c_str()); for (long i = 0; i < ms; ++i) { loop(); ++now_ms; } }
    else if (cmd == "press") pins_in[std::atoi(rest.c_str())] = LOW;
    else if (cmd == "release") pins_in[std::atoi(rest.c_str())] = HIGH;
    else if (cmd == "led") std::printf("LED %d %d %d\n", pwm[r], pwm[g], pwm[b]);
    else { std::fprintf(stderr, "unknown script command %s\n", cmd.c_str()); return 2; }
    std::fflush(stdout);
  }
  return 0;
}
