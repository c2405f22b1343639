# Host unit tests of the bridge core, under AddressSanitizer and UndefinedBehaviorSanitizer.
CC ?= cc
CFLAGS = -std=c11 -Wall -Wextra -Werror -pedantic -Wconversion -Wsign-conversion -g -O1 \
         -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
OUT ?= build

$(OUT)/test_bridge: test_bridge.c ../core/bridge.c ../core/bridge.h
	mkdir -p $(OUT)
	$(CC) $(CFLAGS) -o $@ test_bridge.c ../core/bridge.c

check: $(OUT)/test_bridge
	$(OUT)/test_bridge

.PHONY: check
