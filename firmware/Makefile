# firmware/Makefile: ATmega128 firmware, its simavr harness, flash and fuses.
#   make -C firmware                 ELF + hex, prints avr-size
#   make -C firmware sim             host harness (needs libsimavr-dev)
#   make -C firmware lockstep        liblockstep.so for hopbot sil (ctypes)
#   make -C firmware linksim         UART-to-pty bridge (sim/link_sim.c)
#   make -C firmware hostlib         link/store/validator for the host tests
#   make -C firmware fuzz [FUZZ_SECONDS=600]   libFuzzer run (needs clang)
#   make -C firmware BAUD=500000     another exact U2X baud rate
#   make -C firmware flash PORT=/dev/ttyUSB0 PROGRAMMER=avrisp2
#   make -C firmware fuses PORT=... PROGRAMMER=...
# BUILD=dir puts every output there (the tests build into a temp dir).

MCU      := atmega128
F_CPU    := 16000000UL
BUILD    ?= build
PROGRAMMER ?= avrisp2
PORT     ?= usb
# Fuses (docs/hardware.md): 16 MHz crystal with CKOPT, BOD at 4.0 V,
# EESAVE (the chip erase of make flash keeps the uploaded tables),
# ATmega103 compatibility (M103C) and always-on watchdog (WDTON) cleared.
LFUSE    := 0x3F
HFUSE    := 0xC1
EFUSE    := 0xFF

CC       := avr-gcc
BAUD     ?= 250000
CFLAGS   := -std=c99 -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DHB_BAUD=$(BAUD)UL \
            -Os -Wall -Wextra -Werror \
            -ffunction-sections -fdata-sections -I/usr/include/simavr/avr
# The .mmcu section (simavr's part/clock tag) must sit outside flash, or it
# lands between .text and .data and the initialised data loads wrong.
LDFLAGS  := -mmcu=$(MCU) -Wl,--gc-sections \
            -Wl,--undefined=_mmcu,--section-start=.mmcu=0x910000
SRCS     := main.c pwm.c control.c poly.c footswitch.c table.c watchdog.c \
            active.c store.c frame.c link.c uart.c
OBJS     := $(SRCS:%.c=$(BUILD)/%.o)
HEADERS  := $(wildcard *.h)

.PHONY: all sim lockstep linksim hostlib fuzz fuzzer flash fuses clean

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

# The Timer1 buffer and pin model shared by the harness and the lockstep.
PIN_MODEL := sim/timer1_pins.c sim/timer1_pins.h sim/simutil.h

$(BUILD)/harness: sim/harness.c $(PIN_MODEL) | $(BUILD)
	cc -std=c99 -O2 -Wall -Wextra -Werror -I/usr/include/simavr \
	   sim/harness.c sim/timer1_pins.c -o $@ -lsimavr -lm

lockstep: $(BUILD)/liblockstep.so

$(BUILD)/liblockstep.so: sim/lockstep.c $(PIN_MODEL) | $(BUILD)
	cc -std=c99 -O2 -fPIC -shared -Wall -Wextra -Werror \
	   -I/usr/include/simavr sim/lockstep.c sim/timer1_pins.c -o $@ -lsimavr

linksim: $(BUILD)/link_sim

$(BUILD)/link_sim: sim/link_sim.c sim/simutil.h | $(BUILD)
	cc -std=c99 -O2 -Wall -Wextra -Werror -I/usr/include/simavr $< \
	   -o $@ -lsimavr

# The link, store and validator sources built for the host (host/).
HOST_SRCS := host/host_port.c frame.c link.c store.c table.c active.c
HOST_DEPS := $(HOST_SRCS) $(HEADERS) host/host_port.h
HOST_FLAGS := -std=c99 -DF_CPU=$(F_CPU) -Wall -Wextra -Werror

hostlib: $(BUILD)/liblinkhost.so

$(BUILD)/liblinkhost.so: $(HOST_DEPS) | $(BUILD)
	cc $(HOST_FLAGS) -O2 -fPIC -shared $(HOST_SRCS) -o $@

FUZZ_SECONDS ?= 600
fuzzer: $(BUILD)/fuzz_link

$(BUILD)/fuzz_link: fuzz/fuzz_link.c $(HOST_DEPS) | $(BUILD)
	clang $(HOST_FLAGS) -g -O1 -fsanitize=fuzzer,address,undefined \
	   -fno-sanitize-recover=undefined fuzz/fuzz_link.c $(HOST_SRCS) -o $@

# Crash inputs land in fuzz/crashes/; keep them as regression tests in
# fuzz/regressions/ (tests/test_fuzz.py replays that directory).
fuzz: $(BUILD)/fuzz_link
	mkdir -p $(BUILD)/corpus fuzz/crashes
	$(BUILD)/fuzz_link -max_total_time=$(FUZZ_SECONDS) \
	   -artifact_prefix=fuzz/crashes/ $(BUILD)/corpus fuzz/corpus

flash: $(BUILD)/hopbot.hex
	avrdude -p m128 -c $(PROGRAMMER) -P $(PORT) -U flash:w:$<:i

fuses:
	avrdude -p m128 -c $(PROGRAMMER) -P $(PORT) \
	  -U lfuse:w:$(LFUSE):m -U hfuse:w:$(HFUSE):m -U efuse:w:$(EFUSE):m

clean:
	rm -rf $(BUILD)
