# pfcgen: regenerate, build, test, simulate.  `make demo` and `make test` work on a fresh machine
# (Python 3.11, gcc, make): they create the virtual environment .venv themselves.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PFCGEN := $(VENV)/bin/pfcgen
OUT    ?= out
ROBOTS ?= delta ur5
ROBOT_ARGS := $(foreach r,$(ROBOTS),--robot $(r))
LIBS   := $(foreach r,$(ROBOTS),generated/$(r)/libpfcgen_$(r).so)

.PHONY: all venv generate build test demo figures clean distclean

all: build

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

venv: $(VENV)/.installed

# one folder per robot: generated/<robot>/ (sources, headers, meta, libpfcgen_<robot>.so)
generate: $(VENV)/.installed
	$(PFCGEN) generate $(ROBOT_ARGS)

generated/%/.built: $(VENV)/.installed $(wildcard codegen/*.py codegen/robots/*.py)
	$(PFCGEN) generate --robot $*
	$(PFCGEN) build --robot $*
	touch $@

build: $(foreach r,$(ROBOTS),generated/$(r)/.built)

test: build
	$(PY) -m pytest -q

demo: build
	$(PFCGEN) simulate free-space --out $(OUT)/free_space.npz --plot $(OUT)/free_space
	$(PFCGEN) simulate compliance --out $(OUT)/compliance.npz --plot $(OUT)/compliance
	$(PFCGEN) simulate compliance --config runtime/configs/compliance_position_mode.toml \
	    --out $(OUT)/compliance_position_mode.npz --plot $(OUT)/compliance_position_mode

# the pictures in the README (committed): the two experiments' figures
FIGURES := runtime/figures
figures: build
	$(PFCGEN) simulate free-space --quiet --plot $(FIGURES)/free_space
	$(PFCGEN) simulate compliance --quiet --plot $(FIGURES)/compliance
	$(PY) -m pfcgen.runtime.frames_compare --plot $(FIGURES)/frames

clean:
	find generated -mindepth 1 ! -name README.md -delete
	rm -rf $(OUT) $(EMBED) .pytest_cache

distclean: clean
	rm -rf $(VENV) *.egg-info

# `make bench`: the control step timed side by side (native C, ctypes runtime, CasADi VM, numpy),
# callgrind instruction counts, simulation speed and build time; BENCH_ARGS=--json for JSON.
.PHONY: bench
bench: build
	$(PFCGEN) bench $(BENCH_ARGS)

# -- embeddable C (runtime/embed.py, runtime/embed_template/) ---------------------------------
# `make embed` writes the standalone folder $(EMBED) (generated C, run data, main, Makefile) of
# the robot $(EMBED_ROBOT) (EMBED_ROBOT=ur5 EMBED=embed_ur5 for the arm) and builds it; `make cross`
# also builds and runs it on aarch64 (qemu-aarch64-static) and a Cortex-M7 (qemu-system-arm), and
# prints code size and stack use per target; `make check-c` compiles the generated C with -Werror
# -pedantic under gcc and clang.
EMBED ?= embed
EMBED_ROBOT ?= delta
C_STRICT := -std=c99 -Wall -Wextra -Werror -pedantic

.PHONY: embed cross check-c

embed: build
	$(PFCGEN) embed $(EMBED) --robot $(EMBED_ROBOT)
	$(MAKE) -C $(EMBED)

cross: embed
	$(MAKE) -C $(EMBED) run-fast run-aarch64 run-m7 analysis
	$(PFCGEN) embed $(EMBED) --report

check-c: build
	for r in $(ROBOTS); do \
	  gcc $(C_STRICT) -O2 -c generated/$$r/$${r}_functions.c -o /dev/null && \
	  clang $(C_STRICT) -O2 -c generated/$$r/$${r}_functions.c -o /dev/null || exit 1; done

# Robustness (issue 5): >= 1e6 random inputs into pfc_step under ASan + UBSan, and a soak of
# 1e7 closed-loop steps (2.8 h of robot time) with the generated plant; both print their numbers.
FUZZ_CALLS ?= 1000000
SOAK_STEPS ?= 10000000
.PHONY: fuzz soak
fuzz: $(VENV)/.installed
	$(PY) -m pfcgen.runtime.harness fuzz --calls $(FUZZ_CALLS)

soak: $(VENV)/.installed
	$(PY) -m pfcgen.runtime.harness soak --steps $(SOAK_STEPS)
