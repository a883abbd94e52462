/* Framing, checksums and parsing of the rover line protocol (see protocol.h, PROTOCOL.md). */
#include "protocol.h"

uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    /* CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection. It
     * detects every error burst of up to 16 bits and any 1, 2 or 3 flipped bits in a line. */
    crc ^= (uint16_t)byte << 8;
    for (uint8_t bit = 0; bit < 8; bit++)
        crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    return crc;
}

void line_reader_init(line_reader_t *reader)
{
    reader->len = 0;
    reader->too_long = 0;
    reader->garbage = 0;
}

enum line_status line_reader_feed(line_reader_t *reader, uint8_t byte)
{
    if (byte == '\n') {
        enum line_status status = reader->garbage    ? LINE_GARBAGE
                                  : reader->too_long ? LINE_TOO_LONG
                                                     : LINE_READY;
        reader->too_long = 0;
        reader->garbage = 0;
        if (status != LINE_READY)
            reader->len = 0;
        return status;
    }
    if (byte == '\r')
        return LINE_PENDING; /* a terminal's line ending: ignored */
    if (byte < 0x20 || byte > 0x7E)
        reader->garbage = 1;
    if (reader->len >= LINE_MAX)
        reader->too_long = 1; /* keep dropping bytes until the newline */
    else
        reader->buf[reader->len++] = (char)byte;
    return LINE_PENDING;
}

static int hex_value(char c)
{
    if (c >= '0' && c <= '9')
        return c - '0';
    if (c >= 'A' && c <= 'F')
        return c - 'A' + 10;
    return -1;
}

/* Parses a decimal at *pos up to the next ' ' or '*'; 0 on success. */
static int parse_number(const char *line, uint8_t end, uint8_t *pos, int32_t *out,
                        int allow_sign, int32_t limit)
{
    uint8_t i = *pos;
    int negative = 0;
    if (allow_sign && i < end && line[i] == '-') {
        negative = 1;
        i++;
    }
    uint8_t digits = 0;
    uint32_t value = 0;
    uint32_t most = (uint32_t)limit + (uint32_t)negative;
    while (i < end && line[i] >= '0' && line[i] <= '9') {
        uint32_t digit = (uint32_t)(line[i] - '0');
        if (value > (most - digit) / 10u)
            return -1; /* out of range: checked before it could wrap */
        value = value * 10u + digit;
        digits++;
        i++;
    }
    if (digits == 0)
        return -1;
    *out = negative ? (int32_t)(0u - value) : (int32_t)value;
    *pos = i;
    return 0;
}

enum frame_error frame_parse(const char *line, uint8_t len, frame_t *out)
{
    /* The checksum first: nothing of a line whose checksum fails is looked at. */
    if (len < 6 || line[len - 5] != '*')
        return ERR_SYNTAX;
    uint16_t sent = 0;
    for (uint8_t i = len - 4; i < len; i++) {
        int digit = hex_value(line[i]);
        if (digit < 0)
            return ERR_SYNTAX;
        sent = (uint16_t)((sent << 4) | (uint16_t)digit);
    }
    uint8_t end = len - 5;
    uint16_t crc = 0xFFFF;
    for (uint8_t i = 0; i < end; i++)
        crc = crc16_update(crc, (uint8_t)line[i]);
    if (crc != sent)
        return ERR_CHECKSUM;

    if (end < 3 || line[0] < 'A' || line[0] > 'Z' || line[1] != ' ')
        return ERR_SYNTAX;
    out->verb = line[0];
    uint8_t pos = 2;
    int32_t seq;
    if (parse_number(line, end, &pos, &seq, 0, 65535) != 0)
        return ERR_SYNTAX;
    out->seq = (uint16_t)seq;
    out->argc = 0;
    while (pos < end) {
        if (line[pos] != ' ' || out->argc >= ARGS_MAX)
            return ERR_SYNTAX;
        pos++;
        if (parse_number(line, end, &pos, &out->argv[out->argc], 1, INT32_MAX) != 0)
            return ERR_SYNTAX;
        out->argc++;
    }
    return FRAME_OK;
}

/* Writes a decimal field into out at `at` if it fits before `limit`; 0 when it would not. */
static uint8_t put_field(char *out, uint8_t at, uint8_t limit, uint32_t magnitude, int negative)
{
    char digits[10];
    uint8_t n = 0;
    do {
        digits[n++] = (char)('0' + magnitude % 10u);
        magnitude /= 10u;
    } while (magnitude != 0);
    if (at + negative + n > limit)
        return 0;
    if (negative)
        out[at++] = '-';
    while (n > 0)
        out[at++] = digits[--n];
    return at;
}

static uint8_t put_signed(char *out, uint8_t at, uint8_t limit, int32_t value)
{
    if (value < 0)
        return put_field(out, at, limit, 0u - (uint32_t)value, 1);
    return put_field(out, at, limit, (uint32_t)value, 0);
}

static uint8_t finish(char *out, uint8_t at)
{
    static const char hex[] = "0123456789ABCDEF";
    uint16_t crc = 0xFFFF;
    for (uint8_t i = 0; i < at; i++)
        crc = crc16_update(crc, (uint8_t)out[i]);
    out[at++] = '*';
    for (int8_t shift = 12; shift >= 0; shift -= 4)
        out[at++] = hex[(crc >> shift) & 0xF];
    out[at++] = '\n';
    return at;
}

/* Longest head before the checksum: LINE_MAX minus "*CCCC". */
#define HEAD_MAX (LINE_MAX - 5)

static uint8_t format_args(char *out, uint8_t at, const int32_t *args, uint8_t argc)
{
    for (uint8_t i = 0; i < argc && at != 0; i++) {
        if (at + 1 > HEAD_MAX)
            return 0;
        out[at++] = ' ';
        at = put_signed(out, at, HEAD_MAX, args[i]);
    }
    return at == 0 ? 0 : finish(out, at);
}

uint8_t frame_format_u(char *out, char verb, uint16_t seq, uint32_t first,
                       const int32_t *args, uint8_t argc)
{
    out[0] = verb;
    out[1] = ' ';
    uint8_t at = put_field(out, 2, HEAD_MAX, seq, 0);
    out[at++] = ' ';
    at = put_field(out, at, HEAD_MAX, first, 0);
    return format_args(out, at, args, argc);
}

uint8_t frame_format(char *out, char verb, uint16_t seq, const int32_t *args, uint8_t argc)
{
    out[0] = verb;
    out[1] = ' ';
    uint8_t at = put_field(out, 2, HEAD_MAX, seq, 0);
    return format_args(out, at, args, argc);
}
