// molt reference panel: three buttons (MODE, PIN, REFIND) and one RGB LED showing the box's state.
//
// Boards: Arduino Nano / Uno (ATmega328P), Pro Micro / Leonardo (ATmega32U4), Raspberry Pi Pico
// (RP2040, Earle Philhower's arduino-pico core). Wiring and settings: deploy/panel/README.md.
// Protocol (ASCII lines, 115200 8N1): docs/panel-protocol.md.
//
// LED: idle blue, armed green, shot (recording) red, processing blinking yellow; a SHOT line gives
// two white flashes; a MODE line shows the mode colour for a second (blackball magenta, carom
// cyan, snooker white); OK PIN three green flashes; ERR three red flashes; no word from the box
// for 12 s: off with a dim white blip every 2 s.

#include <Arduino.h>
#include <string.h>

// ---------------------------------------------------------------- settings

#ifndef PANEL_SERIAL
#define PANEL_SERIAL Serial        // USB. For the Jetson's UART (/dev/ttyTHS1) use Serial1.
#endif
#ifndef PANEL_BAUD
#define PANEL_BAUD 115200          // must match [panel] baud in molt.toml
#endif
// #define COMMON_ANODE            // uncomment for a common-anode LED (common leg to 5 V / 3.3 V)

#if defined(ARDUINO_ARCH_RP2040)
const uint8_t PIN_BTN_MODE = 2, PIN_BTN_PIN = 3, PIN_BTN_REFIND = 4;    // GP2..GP4
const uint8_t PIN_LED_R = 13, PIN_LED_G = 14, PIN_LED_B = 15;          // GP13..GP15
#else
const uint8_t PIN_BTN_MODE = 2, PIN_BTN_PIN = 3, PIN_BTN_REFIND = 4;    // D2..D4
const uint8_t PIN_LED_R = 9, PIN_LED_G = 10, PIN_LED_B = 6;            // PWM on Nano and Pro Micro
#endif

const unsigned long DEBOUNCE_MS = 30;
const unsigned long PING_EVERY_MS = 5000;
const unsigned long NO_BOX_AFTER_MS = 12000;
const uint8_t MAX_LINE = 128;      // the protocol's line cap, without the terminator

// ---------------------------------------------------------------- state

enum BoxState { ST_IDLE, ST_ARMED, ST_SHOT, ST_PROCESSING };
const char *const MODES[] = {"blackball", "carom", "snooker"};
const uint8_t N_MODES = 3;

BoxState boxState = ST_IDLE;
int8_t boxMode = -1;               // index into MODES, -1 until the box says
unsigned long lastRxMs = 0;
unsigned long lastPingMs = 0;
bool heardBox = false;

// A short overlay animation on top of the state colour.
enum Overlay { OV_NONE, OV_SHOT, OV_MODE, OV_PIN_OK, OV_ERR };
Overlay overlay = OV_NONE;
unsigned long overlayStartMs = 0;

char line[MAX_LINE + 1];
uint8_t lineLen = 0;
bool lineOverflow = false;

struct Button {
  uint8_t pin;
  bool stable;                     // true = released (INPUT_PULLUP reads HIGH)
  bool lastRead;
  unsigned long changedMs;
};
Button buttons[3] = {{PIN_BTN_MODE, true, true, 0}, {PIN_BTN_PIN, true, true, 0}, {PIN_BTN_REFIND, true, true, 0}};

// ---------------------------------------------------------------- LED

void setLed(uint8_t r, uint8_t g, uint8_t b) {
#ifdef COMMON_ANODE
  r = 255 - r; g = 255 - g; b = 255 - b;
#endif
  analogWrite(PIN_LED_R, r);
  analogWrite(PIN_LED_G, g);
  analogWrite(PIN_LED_B, b);
}

void modeColour(int8_t m, uint8_t *r, uint8_t *g, uint8_t *b) {
  *r = *g = *b = 0;
  if (m == 0) { *r = 255; *b = 255; }                 // blackball: magenta
  else if (m == 1) { *g = 255; *b = 255; }            // carom: cyan
  else if (m == 2) { *r = 255; *g = 255; *b = 255; }  // snooker: white
}

// Flashes: `count` on/off pairs of `periodMs`, true while "on".
bool flashOn(unsigned long elapsed, unsigned long periodMs) {
  return (elapsed / periodMs) % 2 == 0;
}

void renderLed(unsigned long now) {
  unsigned long el = now - overlayStartMs;
  switch (overlay) {
    case OV_SHOT:
      if (el < 800) { if (flashOn(el, 200)) setLed(255, 255, 255); else setLed(0, 0, 0); return; }
      break;
    case OV_MODE:
      if (el < 1000) { uint8_t r, g, b; modeColour(boxMode, &r, &g, &b); setLed(r, g, b); return; }
      break;
    case OV_PIN_OK:
      if (el < 600) { if (flashOn(el, 100)) setLed(0, 255, 0); else setLed(0, 0, 0); return; }
      break;
    case OV_ERR:
      if (el < 600) { if (flashOn(el, 100)) setLed(255, 0, 0); else setLed(0, 0, 0); return; }
      break;
    case OV_NONE:
      break;
  }
  overlay = OV_NONE;
  if (!heardBox || now - lastRxMs > NO_BOX_AFTER_MS) {
    if (now % 2000 < 60) setLed(40, 40, 40); else setLed(0, 0, 0);
    return;
  }
  switch (boxState) {
    case ST_IDLE: setLed(0, 0, 255); break;
    case ST_ARMED: setLed(0, 255, 0); break;
    case ST_SHOT: setLed(255, 0, 0); break;
    case ST_PROCESSING: if (flashOn(now, 250)) setLed(255, 160, 0); else setLed(0, 0, 0); break;
  }
}

void startOverlay(Overlay o, unsigned long now) {
  overlay = o;
  overlayStartMs = now;
}

// ---------------------------------------------------------------- lines from the box

void sendLine(const char *text) {
  PANEL_SERIAL.print(text);
  PANEL_SERIAL.print("\n");
}

// `rest` after the keyword and one space, or NULL if the line is not `keyword` (+ args).
const char *after(const char *text, const char *keyword) {
  size_t n = strlen(keyword);
  if (strncmp(text, keyword, n) != 0) return NULL;
  if (text[n] == '\0') return text + n;
  if (text[n] != ' ') return NULL;
  return text + n + 1;
}

void handleLine(const char *text, unsigned long now) {
  const char *arg;
  if ((arg = after(text, "STATE")) != NULL) {
    if (strcmp(arg, "idle") == 0) boxState = ST_IDLE;
    else if (strcmp(arg, "armed") == 0) boxState = ST_ARMED;
    else if (strcmp(arg, "shot") == 0) boxState = ST_SHOT;
    else if (strcmp(arg, "processing") == 0) boxState = ST_PROCESSING;
  } else if ((arg = after(text, "MODE")) != NULL) {
    for (uint8_t i = 0; i < N_MODES; i++) {
      if (strcmp(arg, MODES[i]) == 0) {
        boxMode = i;
        startOverlay(OV_MODE, now);
      }
    }
  } else if (after(text, "SHOT") != NULL) {
    startOverlay(OV_SHOT, now);
  } else if ((arg = after(text, "OK")) != NULL) {
    if (after(arg, "PIN") != NULL) startOverlay(OV_PIN_OK, now);
  } else if (after(text, "ERR") != NULL) {
    startOverlay(OV_ERR, now);
  }
  // PONG and anything unknown: only proof that the box is there.
}

void readSerial(unsigned long now) {
  while (PANEL_SERIAL.available() > 0) {
    int c = PANEL_SERIAL.read();
    if (c < 0) return;
    if (c == '\n' || c == '\r') {
      if (!lineOverflow && lineLen > 0) {
        line[lineLen] = '\0';
        bool wasAway = !heardBox || now - lastRxMs > NO_BOX_AFTER_MS;
        heardBox = true;
        lastRxMs = now;
        handleLine(line, now);
        if (wasAway && strncmp(line, "STATE", 5) != 0) sendLine("STATUS?");  // catch up after a gap
      }
      lineLen = 0;
      lineOverflow = false;
    } else if (lineLen < MAX_LINE) {
      line[lineLen++] = (char)c;
    } else {
      lineOverflow = true;         // drop the rest of an over-long line
    }
  }
}

// ---------------------------------------------------------------- buttons

void pressed(uint8_t index) {
  if (index == 0) {
    // The next game after the one the box reports (blackball if it has not said yet).
    int8_t next = boxMode < 0 ? 0 : (boxMode + 1) % N_MODES;
    char buf[24];
    strcpy(buf, "MODE ");
    strcat(buf, MODES[next]);
    sendLine(buf);
  } else if (index == 1) {
    sendLine("PIN");
  } else {
    sendLine("REFIND");
  }
}

void pollButtons(unsigned long now) {
  for (uint8_t i = 0; i < 3; i++) {
    Button &b = buttons[i];
    bool r = digitalRead(b.pin) == HIGH;
    if (r != b.lastRead) {
      b.lastRead = r;
      b.changedMs = now;
    } else if (r != b.stable && now - b.changedMs >= DEBOUNCE_MS) {
      b.stable = r;
      if (!r) pressed(i);          // a press pulls the pin to GND
    }
  }
}

// ---------------------------------------------------------------- main

void setup() {
  for (uint8_t i = 0; i < 3; i++) pinMode(buttons[i].pin, INPUT_PULLUP);
  pinMode(PIN_LED_R, OUTPUT);
  pinMode(PIN_LED_G, OUTPUT);
  pinMode(PIN_LED_B, OUTPUT);
  setLed(0, 0, 0);
  PANEL_SERIAL.begin(PANEL_BAUD);
  unsigned long t0 = millis();
  while (!PANEL_SERIAL && millis() - t0 < 2000) {
    // USB boards (32U4, RP2040): wait briefly for the host to open the port.
  }
  sendLine("STATUS?");             // the box answers with STATE, MODE, SHOT, OK STATUS?
  lastPingMs = millis();
}

void loop() {
  unsigned long now = millis();
  readSerial(now);
  pollButtons(now);
  if (now - lastPingMs >= PING_EVERY_MS) {
    lastPingMs = now;
    sendLine("PING");
  }
  renderLed(now);
}
