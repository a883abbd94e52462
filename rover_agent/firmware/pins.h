/* Where things are wired: an Arduino Uno with the Arduino Motor Shield Rev3 on top.
 *
 * Motor shield channel A drives the left wheel, channel B the right one. The encoders
 * (quadrature, A and B) and the sensors go to free pins; see PROTOCOL.md's wiring table.
 */
#ifndef ROVER_PINS_H
#define ROVER_PINS_H

#include <avr/io.h>

/* Channel A (left): PWM on D3 (OC2B), direction D12, brake D9. */
#define LEFT_PWM_DDR DDRD
#define LEFT_PWM_BIT PD3
#define LEFT_PWM_OCR OCR2B
#define LEFT_DIR_DDR DDRB
#define LEFT_DIR_PORT PORTB
#define LEFT_DIR_BIT PB4
#define LEFT_BRAKE_DDR DDRB
#define LEFT_BRAKE_PORT PORTB
#define LEFT_BRAKE_BIT PB1

/* Channel B (right): PWM on D11 (OC2A), direction D13, brake D8. */
#define RIGHT_PWM_DDR DDRB
#define RIGHT_PWM_BIT PB3
#define RIGHT_PWM_OCR OCR2A
#define RIGHT_DIR_DDR DDRB
#define RIGHT_DIR_PORT PORTB
#define RIGHT_DIR_BIT PB5
#define RIGHT_BRAKE_DDR DDRB
#define RIGHT_BRAKE_PORT PORTB
#define RIGHT_BRAKE_BIT PB0

/* Encoders on port D: left A/B on D4/D5, right A/B on D6/D7 (pin-change interrupts). */
#define LEFT_ENC_A PD4
#define LEFT_ENC_B PD5
#define RIGHT_ENC_A PD6
#define RIGHT_ENC_B PD7

/* Gripper servo on D10 (OC1B). */
#define SERVO_DDR DDRB
#define SERVO_BIT PB2

/* Analog: the Sharp IR range sensor on A2, the battery through a 20k/10k divider on A3
 * (A0 and A1 are the shield's current sense). */
#define RANGE_ADC 2
#define BATTERY_ADC 3
#define BATTERY_DIVIDER 3u

#endif
