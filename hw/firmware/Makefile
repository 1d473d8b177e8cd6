# rasterjit device firmware (hw/PROTOCOL.md v1)
#   make host      build/host/librjdev.so: the device core for the host (tests, emulate --core c)
#   make firmware  build/lpc1769/rasterjit.elf and .bin for an LPC1769 (arm-none-eabi-gcc)
#   make host-asan the host library with AddressSanitizer + UBSan (tests/hw/test_hw_firmware.py)
#   make qemu      build/qemu/rasterjit.elf: the same core and flags on QEMU's lm3s6965evb
#                  (a Cortex-M3; emulate --core qemu, the budget in docs/hw.md)
#   make check     compile everything with warnings as errors
CC ?= gcc
ARM_CC ?= arm-none-eabi-gcc
ARM_OBJCOPY ?= arm-none-eabi-objcopy
WARN = -Wall -Wextra -Werror -Wshadow -Wconversion -Wno-sign-conversion
BUILD ?= build

CORE = src/rj_device.c
HDRS = src/rj_device.h

.PHONY: all host host-asan firmware qemu check clean
all: host

host: $(BUILD)/host/librjdev.so

$(BUILD)/host/librjdev.so: $(CORE) $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) -std=c99 -O2 -g $(WARN) -fPIC -shared -Isrc -o $@ $(CORE)

# the same library with AddressSanitizer and UBSan (load with LD_PRELOAD of libasan/libubsan)
host-asan: $(BUILD)/host-asan/librjdev.so

$(BUILD)/host-asan/librjdev.so: $(CORE) $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) -std=c99 -O1 -g $(WARN) -fsanitize=address,undefined -fno-sanitize-recover=all \
	  -fno-omit-frame-pointer -fPIC -shared -Isrc -o $@ $(CORE)

# one set of flags for every ARM image: the QEMU board runs the LPC1769's core as compiled
ARM_FLAGS = -mcpu=cortex-m3 -mthumb -std=c99 -Os -ffunction-sections -fdata-sections $(WARN) -Isrc
ARM_LINK = -nostartfiles -Wl,--gc-sections --specs=nano.specs --specs=nosys.specs
firmware: $(BUILD)/lpc1769/rasterjit.bin $(BUILD)/lpc1769/rasterjit.hex

$(BUILD)/lpc1769/rasterjit.elf: $(CORE) $(HDRS) lpc1769/main.c lpc1769/startup.c lpc1769/lpc1769.h lpc1769/clocks.h lpc1769/lpc1769.ld
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_FLAGS) -Ilpc1769 $(ARM_LINK) -Tlpc1769/lpc1769.ld -Wl,-Map=$(BUILD)/lpc1769/rasterjit.map \
	  -o $@ $(CORE) lpc1769/main.c lpc1769/startup.c

# the boot checksum (vector 7) goes into the .bin, and the .hex is made from that .bin
$(BUILD)/lpc1769/rasterjit.bin: $(BUILD)/lpc1769/rasterjit.elf tools/lpc_checksum.py
	$(ARM_OBJCOPY) -O binary $< $@
	python3 tools/lpc_checksum.py $@

$(BUILD)/lpc1769/rasterjit.hex: $(BUILD)/lpc1769/rasterjit.bin
	$(ARM_OBJCOPY) -I binary -O ihex $< $@

QEMU_SRC = qemu/main.c qemu/startup.c
qemu: $(BUILD)/qemu/rasterjit.elf

$(BUILD)/qemu/rasterjit.elf: $(CORE) $(HDRS) $(QEMU_SRC) qemu/board.h qemu/lm3s6965.h qemu/lm3s6965.ld
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_FLAGS) -Iqemu $(ARM_LINK) -Tqemu/lm3s6965.ld -Wl,-Map=$(BUILD)/qemu/rasterjit.map \
	  -o $@ $(CORE) $(QEMU_SRC)

check: host firmware qemu

clean:
	rm -rf $(BUILD)
