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

.PHONY: all venv generate build test check demo figures docs clean distclean

all: build

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,logs,docs]'
	touch $@

venv: $(VENV)/.installed

# one folder per robot: generated/<robot>/ (sources, headers, meta, libpfcgen_<robot>.so)
generate: $(VENV)/.installed
	$(PFCGEN) generate $(ROBOT_ARGS)

# the C engine's libpfcloop_<robot>.so (runtime/sim/c_engine.py) is built from the loop core in runtime/engine/c/
generated/%/.built: $(VENV)/.installed $(wildcard codegen/*.py codegen/robots/*.py) \
    $(wildcard runtime/engine/c/pfc_*.c runtime/engine/c/pfc_*.h)
	$(PFCGEN) generate --robot $*
	$(PFCGEN) build --robot $*
	touch $@

build: $(foreach r,$(ROBOTS),generated/$(r)/.built)

# `make test`: the whole suite, slow tests included, on every core (pytest-xdist, TEST_WORKERS=1 for
# one process); a module's tests stay on one worker (--dist loadfile), so its fixtures run once; the
# 25 slowest tests are listed at the end. The long series (marker `long`) are `make test-long`'s.
TEST_WORKERS ?= auto
test: build
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not long" --durations=25

.PHONY: test-long
test-long: build
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile -m long

# `make check`: the edit-test loop, the suite without the tests marked slow (pyproject.toml's
# markers), on every core with pytest-xdist (CHECK_ARGS="tests/test_path.py" for one module)
CHECK_ARGS ?=
check: build
	$(PY) -m pytest -q -m "not slow and not long" -n auto $(CHECK_ARGS)

# `make docs`: the documentation site (mkdocs.yml, docs/) into $(OUT)/site, --strict: a warning fails
# (docs/configuration.md is generated: python -m pfcgen.runtime.tools.docs_config --write docs/configuration.md)
docs: $(VENV)/.installed
	$(PY) -m mkdocs build --strict --site-dir $(OUT)/site

demo: build
	$(PFCGEN) simulate free-space --out $(OUT)/free_space.npz --plot $(OUT)/free_space
	$(PFCGEN) simulate compliance --out $(OUT)/compliance.npz --plot $(OUT)/compliance
	$(PFCGEN) simulate compliance --config runtime/configs/compliance_position_mode.toml \
	    --out $(OUT)/compliance_position_mode.npz --plot $(OUT)/compliance_position_mode
	$(PFCGEN) simulate free-space --robot ur5 --out $(OUT)/ur5_free_space.npz --plot $(OUT)/ur5_free_space
	$(PFCGEN) simulate compliance --robot ur5 --out $(OUT)/ur5_compliance.npz --plot $(OUT)/ur5_compliance
	$(PFCGEN) simulate compliance --robot ur5 --config runtime/configs/ur5_compliance_position_mode.toml \
	    --out $(OUT)/ur5_compliance_position_mode.npz --plot $(OUT)/ur5_compliance_position_mode

# the pictures in the README (committed): the two experiments' figures
FIGURES := docs/figures
figures: build
	$(PFCGEN) simulate free-space --quiet --plot $(FIGURES)/free_space
	$(PFCGEN) simulate compliance --quiet --plot $(FIGURES)/compliance
	$(PFCGEN) simulate free-space --robot ur5 --quiet --plot $(FIGURES)/ur5_free_space
	$(PFCGEN) simulate compliance --robot ur5 --quiet --plot $(FIGURES)/ur5_compliance
	$(PY) -m pfcgen.runtime.tools.frames_compare --plot $(FIGURES)/frames
	for r in $(ROBOTS); do for k in swap stream; do \
	  $(PFCGEN) simulate free-space --robot $$r --config runtime/configs/$${r}_path_$$k.toml --quiet \
	    --plot $(FIGURES)/path_changes/$${r}_$$k || exit 1; done; done

# the 7-joint arms' figures in docs/robots.md (generates and builds panda and iiwa14 first)
ROBOTS_7DOF := panda iiwa14
.PHONY: figures-7dof
figures-7dof: $(VENV)/.installed
	for r in $(ROBOTS_7DOF); do \
	  $(PFCGEN) generate --robot $$r && $(PFCGEN) build --robot $$r && \
	  $(PFCGEN) simulate free-space --robot $$r --quiet --plot $(FIGURES)/$${r}_free_space && \
	  $(PFCGEN) simulate compliance --robot $$r --quiet --plot $(FIGURES)/$${r}_compliance || exit 1; done

clean:
	find generated -mindepth 1 ! -name README.md -delete
	rm -rf $(OUT) $(EMBED) .pytest_cache

distclean: clean
	rm -rf $(VENV) *.egg-info

# `make bench`: the control step timed side by side (native C, ctypes runtime, CasADi VM, numpy),
# callgrind instruction counts, simulation speed and build time, for every robot (BENCH_ARGS="--robot ur5"
# for one; --json for JSON).
.PHONY: bench
bench: build
	$(PFCGEN) bench $(BENCH_ARGS)

# -- embeddable C (runtime/tools/embed.py, runtime/tools/embed_template/) ---------------------------------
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
	for r in $(ROBOTS); do for c in generated/$$r/$${r}_*.c; do \
	  gcc $(C_STRICT) -O2 -c $$c -o /dev/null && \
	  clang $(C_STRICT) -O2 -c $$c -o /dev/null || exit 1; done; done

# Robustness (issues 5, 8): >= 1e6 random inputs into pfc_step under ASan + UBSan, for every
# generated robot (FUZZ_ROBOTS="ur5" for some; pfc_step and pfc_step_vo_dc, the velocity observer
# and the predictor around it), and a soak of 1e7 closed-loop steps (2.8 h of
# robot time) with the generated plant; both print their numbers.
FUZZ_CALLS ?= 1000000
FUZZ_ROBOTS ?=
SOAK_STEPS ?= 10000000
.PHONY: fuzz soak fuzz-fmu-valgrind
FMU_FUZZ_CALLS ?= 20000
FMU_VALGRIND_CALLS ?= 200
fuzz: $(VENV)/.installed fuzz-fmu-valgrind
	$(PY) -m pfcgen.runtime.tools.harness fuzz --calls $(FUZZ_CALLS) $(foreach r,$(FUZZ_ROBOTS),--robot $(r))
	$(PY) -m pfcgen.runtime.tools.harness fuzz --step pfc_step_vo_dc --calls $(FUZZ_CALLS) $(foreach r,$(FUZZ_ROBOTS),--robot $(r))
	HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -q tests/test_hostile_config.py tests/test_hostile_api.py
	for r in $(ROBOTS); do for v in 2 3; do for k in controller plant; do \
	  $(PFCGEN) fmu --robot $$r --fmi $$v $$([ $$k = plant ] && echo --plant) $(OUT)/fuzz/$${r}_$${k}_fmi$$v.fmu >/dev/null && \
	  $(PY) -m pfcgen.runtime.tools.fmu_fuzz $(OUT)/fuzz/$${r}_$${k}_fmi$$v.fmu --calls $(FMU_FUZZ_CALLS) --seed $$v \
	  || exit 1; done; done; done

# the FMU fuzz series again under valgrind's memcheck, shorter (the driver is 20-50x slower there)
fuzz-fmu-valgrind: $(VENV)/.installed
	for r in $(ROBOTS); do for v in 2 3; do for k in controller plant; do \
	  $(PFCGEN) fmu --robot $$r --fmi $$v $$([ $$k = plant ] && echo --plant) $(OUT)/fuzz/$${r}_$${k}_fmi$$v.fmu >/dev/null && \
	  $(PY) -m pfcgen.runtime.tools.fmu_fuzz $(OUT)/fuzz/$${r}_$${k}_fmi$$v.fmu --calls $(FMU_VALGRIND_CALLS) --seed $$v --valgrind \
	  || exit 1; done; done; done

SOAK_ROBOTS ?= $(ROBOTS)
soak: $(VENV)/.installed
	for r in $(SOAK_ROBOTS); do $(PY) -m pfcgen.runtime.tools.harness soak --robot $$r --steps $(SOAK_STEPS) || exit 1; done

# Studies at scale (runtime/tools/sweep.py): the shipped studies on a local Dask cluster, tables and
# figures in $(OUT)/sweeps/<study>/; `make sweep-figures` copies their figures to the README's.
STUDIES := notch_displacement free_space_monte_carlo polishing_delta
.PHONY: sweep sweep-figures
sweep: build
	for s in $(STUDIES); do $(PFCGEN) sweep runtime/configs/study_$$s.toml --out $(OUT)/sweeps/$$s || exit 1; done

sweep-figures: sweep
	for s in $(STUDIES); do mkdir -p $(FIGURES)/sweeps/$$s && cp $(OUT)/sweeps/$$s/figures/*.png $(FIGURES)/sweeps/$$s/; done

# -- FMI co-simulation FMUs (runtime/tools/fmu.py, runtime/tools/fmu_template/) ------------------------------
# `make fmu` writes the controller and the plant as FMI 2.0 and 3.0 co-simulation FMUs (binary for
# this platform + sources/) into $(FMU_DIR); FMU_ARGS e.g. --experiment compliance --config x.toml.
# `make fmu-bench` prints the variables, sizes and the time per doStep (FMPy and a native C host).
# FMU_ROBOT: any generated robot (`make fmu FMU_ROBOT=ur5` writes the arm's into $(OUT)/fmu/ur5).
FMU_ROBOT ?= delta
FMU_DIR ?= $(if $(filter delta,$(FMU_ROBOT)),$(OUT)/fmu,$(OUT)/fmu/$(FMU_ROBOT))
FMU_ARGS ?=
.PHONY: fmu fmu-bench
fmu: build
	$(PFCGEN) fmu $(FMU_DIR)/controller_fmi2.fmu --robot $(FMU_ROBOT) --fmi 2 $(FMU_ARGS)
	$(PFCGEN) fmu $(FMU_DIR)/controller_fmi3.fmu --robot $(FMU_ROBOT) --fmi 3 $(FMU_ARGS)
	$(PFCGEN) fmu $(FMU_DIR)/plant_fmi2.fmu --robot $(FMU_ROBOT) --fmi 2 --plant $(FMU_ARGS)
	$(PFCGEN) fmu $(FMU_DIR)/plant_fmi3.fmu --robot $(FMU_ROBOT) --fmi 3 --plant $(FMU_ARGS)

fmu-bench: fmu
	$(PY) -m pfcgen.runtime.tools.fmu_bench $(FMU_DIR)
