/* Mars Yard rover firmware: an ATmega328P (Arduino Uno) with an Arduino Motor Shield Rev3.
 *
 * Two drive motors (PWM and direction, brake), quadrature wheel encoders, a Sharp IR range
 * sensor, the battery voltage through a divider, a gripper servo; the line protocol of
 * PROTOCOL.md over the USB serial port at 115200 baud. Plain avr-libc, no Arduino core.
 *
 * Safety: the motors stop when no valid command arrived for WATCHDOG_MS, and forward motion
 * stops when the range sensor sees something nearer than OBSTACLE_MM. The AVR's own watchdog
 * resets the board if the main loop ever hangs.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdint.h>

#include "pins.h"
#include "protocol.h"

#define BAUD_UBRR 16 /* 115200 baud at 16 MHz with U2X (2.1% error, as the Arduino core) */
#define WATCHDOG_MS 500
#define OBSTACLE_MM 150
#define DEFAULT_REPORT_HZ 20
#define MAX_REPORT_HZ 100
#define ADC_PERIOD_MS 5

/* ---- time: Timer0 in CTC mode, one interrupt a millisecond ---- */
static volatile uint32_t clock_ms;

ISR(TIMER0_COMPA_vect) { clock_ms++; }

static uint32_t millis(void)
{
    uint8_t sreg = SREG;
    cli();
    uint32_t now = clock_ms;
    SREG = sreg;
    return now;
}

/* ---- serial: interrupt-driven rings; a full transmit ring drops the whole line ---- */
#define RX_SIZE 128
#define TX_SIZE 256
static volatile uint8_t rx_ring[RX_SIZE], rx_head, rx_tail;
static volatile uint8_t tx_ring[TX_SIZE], tx_head, tx_tail;
static volatile uint8_t rx_overruns;

ISR(USART_RX_vect)
{
    uint8_t byte = UDR0;
    uint8_t next = (uint8_t)((rx_head + 1) % RX_SIZE);
    if (next == rx_tail) {
        rx_overruns = 1; /* the line in progress is corrupt: the reader refuses it */
        return;
    }
    rx_ring[rx_head] = byte;
    rx_head = next;
}

ISR(USART_UDRE_vect)
{
    if (tx_head == tx_tail) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_ring[tx_tail];
    tx_tail = (uint8_t)(tx_tail + 1); /* TX_SIZE is 256: wraps by itself */
}

static int rx_pop(uint8_t *byte)
{
    if (rx_head == rx_tail)
        return 0;
    *byte = rx_ring[rx_tail];
    rx_tail = (uint8_t)((rx_tail + 1) % RX_SIZE);
    return 1;
}

static uint16_t tx_seq;
static uint16_t tx_dropped;

static void send_line(const char *line, uint8_t len)
{
    uint8_t free_bytes = (uint8_t)(tx_tail - tx_head - 1);
    if (len == 0 || len > free_bytes) {
        tx_dropped++; /* the host sees the gap in sequence numbers */
        tx_seq++;
        return;
    }
    for (uint8_t i = 0; i < len; i++)
        tx_ring[(uint8_t)(tx_head + i)] = (uint8_t)line[i];
    tx_head = (uint8_t)(tx_head + len);
    tx_seq++;
    UCSR0B |= _BV(UDRIE0);
}

static void send(char verb, const int32_t *args, uint8_t argc)
{
    char line[LINE_MAX + 1];
    send_line(line, frame_format(line, verb, tx_seq, args, argc));
}

/* ---- motors: Timer2 fast PWM on OC2B (left, D3) and OC2A (right, D11) ---- */
static int16_t motor_left, motor_right; /* -255..255, as last applied */

static void motor_apply(int16_t left, int16_t right)
{
    motor_left = left;
    motor_right = right;
    if (left < 0)
        LEFT_DIR_PORT &= (uint8_t)~_BV(LEFT_DIR_BIT);
    else
        LEFT_DIR_PORT |= _BV(LEFT_DIR_BIT);
    if (right < 0)
        RIGHT_DIR_PORT &= (uint8_t)~_BV(RIGHT_DIR_BIT);
    else
        RIGHT_DIR_PORT |= _BV(RIGHT_DIR_BIT);
    /* Brake a stopped wheel so that it holds rather than coasts. */
    if (left == 0)
        LEFT_BRAKE_PORT |= _BV(LEFT_BRAKE_BIT);
    else
        LEFT_BRAKE_PORT &= (uint8_t)~_BV(LEFT_BRAKE_BIT);
    if (right == 0)
        RIGHT_BRAKE_PORT |= _BV(RIGHT_BRAKE_BIT);
    else
        RIGHT_BRAKE_PORT &= (uint8_t)~_BV(RIGHT_BRAKE_BIT);
    LEFT_PWM_OCR = (uint8_t)(left < 0 ? -left : left);
    RIGHT_PWM_OCR = (uint8_t)(right < 0 ? -right : right);
}

/* ---- gripper servo: Timer1 fast PWM, 20 ms period, 1..2 ms pulse on OC1B (D10) ---- */
static void servo_apply(int32_t degrees)
{
    OCR1B = (uint16_t)(2000 + degrees * 2000 / 180); /* 0.5 us ticks */
}

/* ---- encoders: pin-change interrupts on port D, quadrature decoded ---- */
static volatile int32_t ticks_left, ticks_right;
static uint8_t encoder_last;

/* Step for (previous AB << 2 | current AB): +1, -1, or 0 for no or an impossible change. */
static const int8_t QUADRATURE[16] = {0, 1, -1, 0, -1, 0, 0, 1, 1, 0, 0, -1, 0, -1, 1, 0};

ISR(PCINT2_vect)
{
    uint8_t now = PIND;
    uint8_t left = (uint8_t)(((encoder_last >> LEFT_ENC_A) & 1) << 3 |
                             ((encoder_last >> LEFT_ENC_B) & 1) << 2 |
                             ((now >> LEFT_ENC_A) & 1) << 1 | ((now >> LEFT_ENC_B) & 1));
    uint8_t right = (uint8_t)(((encoder_last >> RIGHT_ENC_A) & 1) << 3 |
                              ((encoder_last >> RIGHT_ENC_B) & 1) << 2 |
                              ((now >> RIGHT_ENC_A) & 1) << 1 | ((now >> RIGHT_ENC_B) & 1));
    ticks_left += QUADRATURE[left];
    ticks_right += QUADRATURE[right];
    encoder_last = now;
}

static void read_ticks(int32_t *left, int32_t *right)
{
    uint8_t sreg = SREG;
    cli();
    *left = ticks_left;
    *right = ticks_right;
    SREG = sreg;
}

/* ---- analog: the range sensor and the battery, converted in turn, never waited for ---- */
static uint16_t range_mm;   /* 0: nothing within the sensor's reach */
static uint16_t battery_mv;
static uint8_t adc_channel = RANGE_ADC;
static uint32_t adc_due;

static void adc_start(uint8_t channel)
{
    ADMUX = (uint8_t)(_BV(REFS0) | channel); /* AVcc reference */
    ADCSRA |= _BV(ADSC);
}

static void adc_poll(uint32_t now)
{
    if (ADCSRA & _BV(ADSC))
        return;
    if ((int32_t)(now - adc_due) < 0)
        return;
    uint32_t millivolts = (uint32_t)ADC * 5000u / 1023u;
    if (adc_channel == RANGE_ADC) {
        /* Sharp GP2Y0A21: about 27 cm per volt over 10..80 cm. */
        uint32_t mm = millivolts < 300 ? 0 : 270000u / millivolts;
        range_mm = (uint16_t)(mm > 800 ? 0 : mm);
        adc_channel = BATTERY_ADC;
    } else {
        battery_mv = (uint16_t)(millivolts * BATTERY_DIVIDER);
        adc_channel = RANGE_ADC;
    }
    adc_due = now + ADC_PERIOD_MS;
    adc_start(adc_channel);
}

/* ---- the protocol's state ---- */
static uint8_t handshaken;
/* In .noinit: early_init sets it before the C runtime clears .bss. */
static uint8_t boot_cause __attribute__((section(".noinit")));
static uint32_t last_command_ms;
static uint8_t watchdog_tripped;
static uint8_t obstacle_stop;
static uint8_t report_hz = DEFAULT_REPORT_HZ;
static uint32_t next_report_ms;
static uint16_t errors[5]; /* by enum frame_error */

enum { FLAG_WATCHDOG = 1, FLAG_OBSTACLE = 2, FLAG_HANDSHAKEN = 4 };

static void reply(char verb, uint16_t seq, int32_t value, uint8_t with_value)
{
    int32_t args[2] = {seq, value};
    send(verb, args, with_value ? 2 : 1);
}

static void refuse_line(enum frame_error kind)
{
    errors[kind]++;
    int32_t args[2] = {kind, errors[kind]};
    send('E', args, 2);
}

static uint8_t obstacle_near(void) { return range_mm != 0 && range_mm < OBSTACLE_MM; }

static int in_range(int32_t value, int32_t low, int32_t high)
{
    return value >= low && value <= high;
}

static void on_command(const frame_t *frame, uint32_t now)
{
    const int32_t *a = frame->argv;
    if (frame->verb == 'H') {
        if (frame->argc != 1) {
            reply('N', frame->seq, REFUSE_ARGS, 1);
            return;
        }
        handshaken = a[0] == PROTOCOL_VERSION;
        last_command_ms = now;
        int32_t args[5] = {frame->seq, PROTOCOL_VERSION, FIRMWARE_MAJOR, FIRMWARE_MINOR,
                           boot_cause};
        send('V', args, 5);
        return;
    }
    if (!handshaken) {
        reply('N', frame->seq, REFUSE_HANDSHAKE, 1);
        return;
    }
    switch (frame->verb) {
    case 'M':
        if (frame->argc != 2 || !in_range(a[0], -255, 255) || !in_range(a[1], -255, 255)) {
            reply('N', frame->seq, REFUSE_ARGS, 1);
            return;
        }
        watchdog_tripped = 0;
        if (obstacle_near() && a[0] + a[1] > 0) {
            motor_apply(0, 0); /* not even a moment forwards into it */
            obstacle_stop = 1;
        } else {
            motor_apply((int16_t)a[0], (int16_t)a[1]);
        }
        break;
    case 'X':
        if (frame->argc != 0) {
            reply('N', frame->seq, REFUSE_ARGS, 1);
            return;
        }
        motor_apply(0, 0);
        break;
    case 'S':
        if (frame->argc != 1 || !in_range(a[0], 0, 180)) {
            reply('N', frame->seq, REFUSE_ARGS, 1);
            return;
        }
        servo_apply(a[0]);
        break;
    case 'R':
        if (frame->argc != 1 || !in_range(a[0], 0, MAX_REPORT_HZ)) {
            reply('N', frame->seq, REFUSE_ARGS, 1);
            return;
        }
        report_hz = (uint8_t)a[0];
        next_report_ms = now;
        break;
    case 'P':
        if (frame->argc != 0) {
            reply('N', frame->seq, REFUSE_ARGS, 1);
            return;
        }
        break;
    default:
        reply('N', frame->seq, REFUSE_VERB, 1);
        return;
    }
    last_command_ms = now; /* only an accepted command feeds the watchdog */
    reply('A', frame->seq, 0, 0);
}

static void report(uint32_t now)
{
    int32_t left, right;
    read_ticks(&left, &right);
    uint8_t flags = (uint8_t)((watchdog_tripped ? FLAG_WATCHDOG : 0) |
                              (obstacle_stop ? FLAG_OBSTACLE : 0) |
                              (handshaken ? FLAG_HANDSHAKEN : 0));
    int32_t args[5] = {left, right, range_mm, battery_mv, flags};
    char line[LINE_MAX + 1];
    send_line(line, frame_format_u(line, 'T', tx_seq, now, args, 5));
}

static void safety(uint32_t now)
{
    if (!watchdog_tripped && (motor_left != 0 || motor_right != 0) &&
        now - last_command_ms > WATCHDOG_MS) {
        motor_apply(0, 0);
        watchdog_tripped = 1;
        int32_t args[1] = {(int32_t)(now - last_command_ms)};
        send('W', args, 1);
    }
    /* Forward motion into something near stops; turning and reversing away stay allowed. */
    uint8_t near = obstacle_near();
    if (near && motor_left + motor_right > 0) {
        motor_apply(0, 0);
        obstacle_stop = 1;
    } else if (!near) {
        obstacle_stop = 0;
    }
}

/* After a watchdog reset the AVR watchdog stays on: turn it off before anything else. */
void early_init(void) __attribute__((naked, used, section(".init3")));
void early_init(void)
{
    boot_cause = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

static void hardware_init(void)
{
    /* Timer0: CTC, prescaler 64, 250 counts: 1 kHz. */
    TCCR0A = _BV(WGM01);
    OCR0A = 249;
    TCCR0B = _BV(CS01) | _BV(CS00);
    TIMSK0 = _BV(OCIE0A);

    /* Timer2: fast PWM, both outputs non-inverting, prescaler 64 (976 Hz). */
    LEFT_PWM_DDR |= _BV(LEFT_PWM_BIT);
    RIGHT_PWM_DDR |= _BV(RIGHT_PWM_BIT);
    TCCR2A = _BV(COM2A1) | _BV(COM2B1) | _BV(WGM21) | _BV(WGM20);
    TCCR2B = _BV(CS22);
    LEFT_DIR_DDR |= _BV(LEFT_DIR_BIT);
    RIGHT_DIR_DDR |= _BV(RIGHT_DIR_BIT);
    LEFT_BRAKE_DDR |= _BV(LEFT_BRAKE_BIT);
    RIGHT_BRAKE_DDR |= _BV(RIGHT_BRAKE_BIT);
    motor_apply(0, 0);

    /* Timer1: fast PWM with ICR1 as top, prescaler 8: 20 ms frames; servo centred. */
    SERVO_DDR |= _BV(SERVO_BIT);
    TCCR1A = _BV(COM1B1) | _BV(WGM11);
    TCCR1B = _BV(WGM13) | _BV(WGM12) | _BV(CS11);
    ICR1 = 39999;
    servo_apply(90);

    /* Encoders: inputs with pull-ups, pin-change interrupts on their four pins. */
    uint8_t encoder_pins = _BV(LEFT_ENC_A) | _BV(LEFT_ENC_B) | _BV(RIGHT_ENC_A) | _BV(RIGHT_ENC_B);
    DDRD &= (uint8_t)~encoder_pins;
    PORTD |= encoder_pins;
    encoder_last = PIND;
    PCMSK2 = encoder_pins;
    PCICR |= _BV(PCIE2);

    /* ADC: prescaler 128 (125 kHz). */
    ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);
    adc_start(adc_channel);

    /* USART0: 115200 8N1 with receive and transmit interrupts. */
    UCSR0A = _BV(U2X0);
    UBRR0H = 0;
    UBRR0L = BAUD_UBRR;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

int main(void)
{
    static line_reader_t reader;
    hardware_init();
    line_reader_init(&reader);
    wdt_enable(WDTO_250MS);
    sei();
    {
        /* A reset may have cut a line in the middle: end it, so that the banner arrives whole. */
        send_line("\n", 1);
        tx_seq = 0;
        int32_t args[4] = {PROTOCOL_VERSION, FIRMWARE_MAJOR, FIRMWARE_MINOR, boot_cause};
        send('B', args, 4); /* announces a (re)start: the host must shake hands again */
    }
    set_sleep_mode(SLEEP_MODE_IDLE);
    for (;;) {
        wdt_reset();
        uint32_t now = millis();
        uint8_t byte;
        while (rx_pop(&byte)) {
            if (rx_overruns) {
                rx_overruns = 0;
                reader.garbage = 1;
            }
            enum line_status status = line_reader_feed(&reader, byte);
            if (status == LINE_TOO_LONG) {
                refuse_line(ERR_TOO_LONG);
            } else if (status == LINE_GARBAGE) {
                refuse_line(ERR_GARBAGE);
            } else if (status == LINE_READY) {
                frame_t frame;
                enum frame_error error = frame_parse(reader.buf, reader.len, &frame);
                reader.len = 0;
                if (error == FRAME_OK)
                    on_command(&frame, now);
                else
                    refuse_line(error);
            }
        }
        adc_poll(now);
        safety(now);
        if (report_hz != 0 && (int32_t)(now - next_report_ms) >= 0) {
            report(now);
            next_report_ms += 1000u / report_hz;
            if ((int32_t)(now - next_report_ms) > 0)
                next_report_ms = now; /* fell behind (a burst of input): no catch-up storm */
        }
        /* Sleep until the next interrupt (the millisecond tick or a received byte). */
        cli();
        if (rx_head == rx_tail) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
