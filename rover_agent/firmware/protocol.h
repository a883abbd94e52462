/* The rover's serial line protocol: framing, checksums and parsing (see PROTOCOL.md).
 *
 * Portable C with no I/O: the firmware feeds it bytes from the UART, and the same code
 * compiles on a desktop for tests. A line is "<VERB> <SEQ>[ <ARG>]...*<CRC>\n" where CRC
 * is four upper-case hex digits of CRC-16/CCITT-FALSE over everything before the '*'.
 */
#ifndef ROVER_PROTOCOL_H
#define ROVER_PROTOCOL_H

#include <stdint.h>

#define PROTOCOL_VERSION 1
#define FIRMWARE_MAJOR 1
#define FIRMWARE_MINOR 0

#define LINE_MAX 64   /* bytes of a line before its '\n', checksum included */
#define ARGS_MAX 6

/* What a byte fed to the line reader completed. */
enum line_status {
    LINE_PENDING = 0, /* nothing yet */
    LINE_READY,       /* a line of printable bytes is in reader.buf (len bytes, no '\n') */
    LINE_TOO_LONG,    /* a line longer than LINE_MAX ended: refused */
    LINE_GARBAGE,     /* a line with a byte outside printable ASCII ended: refused */
};

/* Why a complete line was refused (the E report's kind). */
enum frame_error {
    FRAME_OK = 0,
    ERR_CHECKSUM = 1,
    ERR_SYNTAX = 2,
    ERR_TOO_LONG = 3,
    ERR_GARBAGE = 4,
};

/* Why a well-formed command was refused (the N reply's code). */
enum refusal {
    REFUSE_VERB = 1,      /* unknown verb */
    REFUSE_ARGS = 2,      /* wrong number of arguments or one out of range */
    REFUSE_HANDSHAKE = 3, /* no successful H yet */
};

typedef struct {
    char buf[LINE_MAX];
    uint8_t len;
    uint8_t too_long;
    uint8_t garbage;
} line_reader_t;

typedef struct {
    char verb;
    uint16_t seq;
    uint8_t argc;
    int32_t argv[ARGS_MAX];
} frame_t;

uint16_t crc16_update(uint16_t crc, uint8_t byte);
void line_reader_init(line_reader_t *reader);
enum line_status line_reader_feed(line_reader_t *reader, uint8_t byte);
enum frame_error frame_parse(const char *line, uint8_t len, frame_t *out);
/* Writes the framed line with its '\n' into out (at least LINE_MAX + 1 bytes); returns its
 * length, or 0 when it would not fit. Arguments are signed unless the verb's field is a
 * counter, which callers pass already reduced to int32 range. */
uint8_t frame_format(char *out, char verb, uint16_t seq, const int32_t *args, uint8_t argc);
/* As frame_format, with one leading unsigned field (a millisecond clock). */
uint8_t frame_format_u(char *out, char verb, uint16_t seq, uint32_t first,
                       const int32_t *args, uint8_t argc);

#endif
