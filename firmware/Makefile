# firmware/Makefile: ATmega128 firmware, its simavr harness, flash and fuses.
#   make -C firmware                 ELF + hex, prints avr-size
#   make -C firmware sim             host harness (needs libsimavr-dev)
#   make -C firmware flash PORT=/dev/ttyUSB0 PROGRAMMER=avrisp2
#   make -C firmware fuses PORT=... PROGRAMMER=...
# BUILD=dir puts every output there (the tests build into a temp dir).

MCU      := atmega128
F_CPU    := 16000000UL
BUILD    ?= build
PROGRAMMER ?= avrisp2
PORT     ?= usb
# Fuses (docs/hardware.md): 16 MHz crystal with CKOPT, BOD at 4.0 V,
# ATmega103 compatibility (M103C) and always-on watchdog (WDTON) cleared.
LFUSE    := 0x3F
HFUSE    := 0xC9
EFUSE    := 0xFF

CC       := avr-gcc
CFLAGS   := -std=c99 -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -Wall -Wextra -Werror \
            -ffunction-sections -fdata-sections -I/usr/include/simavr/avr
# The .mmcu section (simavr's part/clock tag) must sit outside flash, or it
# lands between .text and .data and the initialised data loads wrong.
LDFLAGS  := -mmcu=$(MCU) -Wl,--gc-sections \
            -Wl,--undefined=_mmcu,--section-start=.mmcu=0x910000
SRCS     := main.c pwm.c control.c poly.c footswitch.c table.c watchdog.c
OBJS     := $(SRCS:%.c=$(BUILD)/%.o)
HEADERS  := $(wildcard *.h)

.PHONY: all sim flash fuses clean

all: $(BUILD)/hopbot.hex
	avr-size --format=avr --mcu=$(MCU) $(BUILD)/hopbot.elf

$(BUILD):
	mkdir -p $(BUILD)

$(BUILD)/%.o: %.c $(HEADERS) | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/hopbot.elf: $(OBJS)
	$(CC) $(LDFLAGS) $(OBJS) -o $@

$(BUILD)/hopbot.hex: $(BUILD)/hopbot.elf
	avr-objcopy -O ihex -j .text -j .data $< $@

sim: $(BUILD)/harness

$(BUILD)/harness: sim/harness.c | $(BUILD)
	cc -std=c99 -O2 -Wall -Wextra -Werror -I/usr/include/simavr $< \
	   -o $@ -lsimavr -lm

flash: $(BUILD)/hopbot.hex
	avrdude -p m128 -c $(PROGRAMMER) -P $(PORT) -U flash:w:$<:i

fuses:
	avrdude -p m128 -c $(PROGRAMMER) -P $(PORT) \
	  -U lfuse:w:$(LFUSE):m -U hfuse:w:$(HFUSE):m -U efuse:w:$(EFUSE):m

clean:
	rm -rf $(BUILD)
