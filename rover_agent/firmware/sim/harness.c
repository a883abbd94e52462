/* A test bench for the rover firmware: the real image in simavr, its UART on a pseudo-terminal.
 *
 *   harness FIRMWARE.elf
 *
 * Prints "PTY <path>" once the serial port is up, then "MOTOR <ms> <left> <right>" whenever
 * the signed PWM (-255..255) on a wheel changes and "SERVO <ms> <pulse us>" for the gripper,
 * <ms> being the simulated clock. Reads commands on stdin: "range MM" (an object at MM
 * millimetres, 0 for none), "battery MV", "reset" (the reset button), "quit".
 *
 * The world it simulates: each wheel turns at PWM/255 of MAX_WHEEL_RAD_S, braked at 0, and
 * its encoder gives ENCODER_TICKS quadrature edges a revolution on the firmware's pins. The
 * simulation is held to real time, so the firmware's 500 ms watchdog is 500 ms of wall time.
 */
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_ioport.h"
#include "parts/uart_pty.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_time.h"

#define MAX_WHEEL_RAD_S 12.0
#define ENCODER_TICKS 360.0
#define STEP_US 250

/* Data-space addresses on the ATmega328P. */
#define REG_PORTB 0x25
#define REG_OCR1BL 0x8A
#define REG_OCR1BH 0x8B
#define REG_OCR2A 0xB3
#define REG_OCR2B 0xB4

typedef struct {
    const char *name;
    int pwm_reg, dir_bit, brake_bit, pin_a, pin_b;
    double position; /* encoder edges, continuous */
    long count;      /* edges put on the pins */
    int shown;       /* last signed PWM printed */
} wheel_t;

static avr_t *avr;
static uart_pty_t uart;
static wheel_t wheels[2] = {
    {"left", REG_OCR2B, 4, 1, 4, 5, 0, 0, 0},
    {"right", REG_OCR2A, 5, 0, 6, 7, 0, 0, 0},
};
static int servo_shown = -1;
static struct timespec started;

static double sim_ms(void) { return (double)avr->cycle * 1000.0 / (double)avr->frequency; }

static double wall_ms(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)(now.tv_sec - started.tv_sec) * 1000.0 +
           (double)(now.tv_nsec - started.tv_nsec) / 1e6;
}

static int signed_pwm(const wheel_t *w)
{
    uint8_t portb = avr->data[REG_PORTB];
    if (portb & (1 << w->brake_bit))
        return 0;
    int duty = avr->data[w->pwm_reg];
    return (portb & (1 << w->dir_bit)) ? duty : -duty;
}

static void put_edge(wheel_t *w)
{
    /* Gray code A,B: 00 01 11 10 forwards, as the firmware decodes it. */
    static const int gray[4] = {0, 1, 3, 2};
    int ab = gray[w->count & 3];
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), w->pin_a), (ab >> 1) & 1);
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), w->pin_b), ab & 1);
}

static avr_cycle_count_t world_step(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)param;
    for (int i = 0; i < 2; i++) {
        wheel_t *w = &wheels[i];
        int pwm = signed_pwm(w);
        if (pwm != w->shown) {
            w->shown = pwm;
            printf("MOTOR %.1f %d %d\n", sim_ms(), wheels[0].shown, wheels[1].shown);
            fflush(stdout);
        }
        double rad_s = pwm / 255.0 * MAX_WHEEL_RAD_S;
        w->position += rad_s * ENCODER_TICKS / (2.0 * M_PI) * STEP_US * 1e-6;
        long target = (long)floor(w->position);
        if (target != w->count) { /* at most one edge a step at these speeds */
            w->count += target > w->count ? 1 : -1;
            put_edge(w);
        }
    }
    int pulse = (avr->data[REG_OCR1BL] | avr->data[REG_OCR1BH] << 8) / 2;
    if (pulse != servo_shown) {
        servo_shown = pulse;
        printf("SERVO %.1f %d\n", sim_ms(), pulse);
        fflush(stdout);
    }
    return when + avr_usec_to_cycles(a, STEP_US);
}

static int range_now, battery_now;

static void set_range(int mm)
{
    range_now = mm;
    /* The Sharp sensor's curve as the firmware reads it: about 27 cm per volt. */
    int millivolts = mm <= 0 ? 100 : 270000 / mm;
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC2), millivolts);
}

static void set_battery(int millivolts)
{
    battery_now = millivolts;
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC3), millivolts / 3);
}

static void press_reset(void)
{
    /* simavr's reset also drops its cycle timers and the analog inputs: put them back. */
    avr_reset(avr);
    avr_cycle_timer_register_usec(avr, STEP_US, world_step, NULL);
    set_range(range_now);
    set_battery(battery_now);
}

/* Returns 0 to stop. */
static int read_commands(void)
{
    static char line[128];
    static size_t len;
    char chunk[64];
    ssize_t got = read(STDIN_FILENO, chunk, sizeof chunk);
    if (got == 0)
        return 0; /* the test went away */
    for (ssize_t i = 0; i < got; i++) {
        if (chunk[i] != '\n') {
            if (len < sizeof line - 1)
                line[len++] = chunk[i];
            continue;
        }
        line[len] = 0;
        len = 0;
        int value;
        if (sscanf(line, "range %d", &value) == 1)
            set_range(value);
        else if (sscanf(line, "battery %d", &value) == 1)
            set_battery(value);
        else if (strcmp(line, "reset") == 0)
            press_reset();
        else if (strcmp(line, "quit") == 0)
            return 0;
        else
            fprintf(stderr, "harness: unknown command '%s'\n", line);
    }
    return 1;
}

/* Hold simulated time to wall time: sleep while the simulation is ahead. */
static void keep_real_time(double ahead_slack_ms)
{
    double ahead = sim_ms() - wall_ms();
    if (ahead > ahead_slack_ms) {
        struct timespec pause = {0, (long)(ahead * 1e6)};
        nanosleep(&pause, NULL);
    }
}

static void on_sleep(avr_t *a, avr_cycle_count_t how_long)
{
    /* The firmware sleeps until its next interrupt; simavr skips the cycles, we wait them. */
    (void)a;
    (void)how_long;
    keep_real_time(1.0);
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: harness FIRMWARE.elf\n");
        return 2;
    }
    elf_firmware_t firmware;
    memset(&firmware, 0, sizeof firmware);
    if (elf_read_firmware(argv[1], &firmware) != 0) {
        fprintf(stderr, "harness: cannot read %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) {
        fprintf(stderr, "harness: simavr has no atmega328p\n");
        return 2;
    }
    avr_init(avr);
    avr_load_firmware(avr, &firmware);
    avr->frequency = 16000000;
    avr->vcc = avr->avcc = avr->aref = 5000;
    avr->sleep = on_sleep;
    avr->log = LOG_WARNING;

    uart_pty_init(avr, &uart);
    uart_pty_connect(&uart, '0');
    set_range(0);
    set_battery(7400);
    avr_cycle_timer_register_usec(avr, STEP_US, world_step, NULL);

    fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);
    printf("PTY %s\n", uart.port[0].slavename);
    fflush(stdout);

    clock_gettime(CLOCK_MONOTONIC, &started);
    for (unsigned long n = 0;; n++) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "harness: the firmware stopped (state %d)\n", state);
            break;
        }
        if ((n & 0x3FF) == 0) {
            keep_real_time(1.0);
            if (!read_commands())
                break;
        }
    }
    uart_pty_stop(&uart);
    return 0;
}
