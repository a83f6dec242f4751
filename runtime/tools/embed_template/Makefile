# Standalone pfcgen closed loop: generated C, run data and a small main. No Python needed.
#
#   make            build ./pfc_loop (host, gcc)         make run       periodic 1 kHz run -> log.csv
#   make CC=clang   the same with clang                  make run-fast  as fast as possible
#   make valgrind   memcheck on a short run              make aarch64 / run-aarch64 (qemu-aarch64-static)
#   make m7 / run-m7   Cortex-M7 bare metal under qemu-system-arm -M mps2-an500 (semihosting);
#                      M7_STEPS=n runs n periods (default 100)
#   make count-m7      instructions of one pfc_step on the M7 (QEMU -icount shift=0, SysTick)
#   make analysis      objects with -fstack-usage/-fcallgraph-info for host, aarch64, m7 in build/
# robot.mk (written by pfcgen embed): ROBOT = the robot whose generated C this folder holds;
# LOOP_DEFS = the loop core's controller step (pfc_step_dc with delay compensation); DRIVE = the
# encoder and drive model's files where the run has one (pfc_drive.c/.h)
include robot.mk
CC       = cc
OPT      = -O2
CSTD     = -std=c99 -Wall -Wextra -Werror -pedantic -ffp-contract=off $(LOOP_DEFS)
FN       = $(ROBOT)_functions
LOOP_SRC = run_data.c pfc_loop.c $(filter %.c,$(DRIVE))
LIB_SRC  = $(FN).c $(LOOP_SRC)
HDR      = pfcgen.h $(ROBOT).h $(ROBOT)_functions.h run_data.h pfc_loop.h pfc_loop_sizes.h $(filter %.h,$(DRIVE))
STEPS    =

AARCH64_CC = aarch64-linux-gnu-gcc
QEMU_AARCH64 = qemu-aarch64-static
M7_CC    = arm-none-eabi-gcc
M7_FLAGS = -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb
QEMU_ARM = qemu-system-arm

.PHONY: all run run-fast valgrind aarch64 run-aarch64 m7 run-m7 count-m7 analysis clean

all: pfc_loop

pfc_loop: main.c $(LIB_SRC) $(HDR)
	$(CC) $(CSTD) $(OPT) main.c $(LIB_SRC) -o $@ -lm

run: pfc_loop
	./pfc_loop -o log.csv $(if $(STEPS),-n $(STEPS))

run-fast: pfc_loop
	./pfc_loop --fast -o log.csv $(if $(STEPS),-n $(STEPS))

valgrind: pfc_loop
	valgrind --tool=memcheck --error-exitcode=1 --leak-check=full --show-leak-kinds=all \
	  --errors-for-leak-kinds=all ./pfc_loop --fast -q -n $(or $(STEPS),500) -o valgrind_log.csv

aarch64: pfc_loop.aarch64

# The cross targets link the very objects `make analysis` measures (one compile of the generated C each).
pfc_loop.aarch64: main.c $(LOOP_SRC) $(HDR) build/aarch64/$(FN).o
	$(AARCH64_CC) $(CSTD) $(OPT) -static main.c $(LOOP_SRC) build/aarch64/$(FN).o -o $@ -lm

run-aarch64: pfc_loop.aarch64
	$(QEMU_AARCH64) ./pfc_loop.aarch64 --fast -o log_aarch64.csv $(if $(STEPS),-n $(STEPS))

m7: pfc_m7.elf

pfc_m7.elf: main_m7.c startup_m7.c mps2_an500.ld $(LOOP_SRC) $(HDR) build/m7/$(FN).o
	$(M7_CC) $(CSTD) $(OPT) $(M7_FLAGS) $(if $(M7_STEPS),-DPFC_M7_STEPS=$(M7_STEPS)) --specs=rdimon.specs \
	  -T mps2_an500.ld main_m7.c startup_m7.c $(LOOP_SRC) build/m7/$(FN).o -o $@ -lm

# instructions of one pfc_step on the M7 (count_m7.c): QEMU at one instruction per ns (-icount shift=0)
pfc_count_m7.elf: count_m7.c startup_m7.c mps2_an500.ld $(LIB_SRC) $(HDR)
	$(M7_CC) $(CSTD) $(OPT) $(M7_FLAGS) --specs=rdimon.specs -T mps2_an500.ld \
	  count_m7.c startup_m7.c $(LIB_SRC) -o $@ -lm

count-m7: pfc_count_m7.elf
	$(QEMU_ARM) -M mps2-an500 -icount shift=0 -nographic -monitor none -serial none \
	  -semihosting-config enable=on,target=native -kernel pfc_count_m7.elf > count_m7.txt
	@cat count_m7.txt

run-m7: pfc_m7.elf
	$(QEMU_ARM) -M mps2-an500 -nographic -monitor none -serial none \
	  -semihosting-config enable=on,target=native -kernel pfc_m7.elf > log_m7.txt
	@tail -n 3 log_m7.txt

# Code size and stack use of the generated functions on each target: build/<target>/
# $(ROBOT)_functions.o (one section per function), .su (frame of every function) and .ci
# (call graph with frames, to add up the deepest chain below pfc_step).
ANALYSIS_FLAGS = $(CSTD) $(OPT) -ffunction-sections -fstack-usage -fcallgraph-info=su
analysis: build/host/$(FN).o build/aarch64/$(FN).o build/m7/$(FN).o

build/host/$(FN).o: $(FN).c $(FN).h
	mkdir -p $(@D) && cd $(@D) && $(CC) $(ANALYSIS_FLAGS) -c ../../$(FN).c
build/aarch64/$(FN).o: $(FN).c $(FN).h
	mkdir -p $(@D) && cd $(@D) && $(AARCH64_CC) $(ANALYSIS_FLAGS) -c ../../$(FN).c
build/m7/$(FN).o: $(FN).c $(FN).h
	mkdir -p $(@D) && cd $(@D) && $(M7_CC) $(ANALYSIS_FLAGS) $(M7_FLAGS) -c ../../$(FN).c

clean:
	rm -rf pfc_loop pfc_loop.aarch64 pfc_m7.elf pfc_count_m7.elf build *.csv log_m7.txt count_m7.txt
