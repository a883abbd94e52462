# The rover firmware, built with Debian's gcc-avr and avr-libc (no Arduino core needed):
#   make            build/rover.elf and build/rover.hex
#   make flash PORT=/dev/ttyACM0   upload it to an Uno through its bootloader (avrdude)
#   make harness    build/harness: the simavr test bench (needs libsimavr-dev)
BUILD ?= build
MCU := atmega328p
F_CPU := 16000000UL
CFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu11 -Wall -Wextra -Werror \
          -ffunction-sections -fdata-sections
SOURCES := rover.c protocol.c
HEADERS := protocol.h pins.h

.PHONY: all flash harness clean

all: $(BUILD)/rover.hex

$(BUILD)/rover.elf: $(SOURCES) $(HEADERS)
	@mkdir -p $(BUILD)
	avr-gcc $(CFLAGS) -Wl,--gc-sections -o $@ $(SOURCES)
	avr-size $@

$(BUILD)/rover.hex: $(BUILD)/rover.elf
	avr-objcopy -O ihex -R .eeprom $< $@

PORT ?= /dev/ttyACM0
flash: $(BUILD)/rover.hex
	avrdude -p $(MCU) -c arduino -P $(PORT) -b 115200 -U flash:w:$<:i

harness: $(BUILD)/harness

$(BUILD)/harness: sim/harness.c
	@mkdir -p $(BUILD)
	cc -O2 -Wall -Wextra -I/usr/include/simavr -o $@ $< -lsimavr -lsimavrparts -lpthread -lutil -lm

clean:
	rm -rf $(BUILD)
