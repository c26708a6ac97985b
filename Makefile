# deltactl: `make study` runs the paper's comparison, `make test` runs the tests.
# Each target creates .venv and installs what it needs on first use.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: study derive test bench tables real-robot identification adaptive planning lint clean example lib \
  install c-check mutate memory

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[derive,test]'
	touch $(STAMP)

study: $(STAMP)
	$(VENV)/bin/deltactl compare --out results --force
	@echo "results in results/ (comparison.md, comparison.png, one folder per controller)"

derive: $(STAMP)
	PYTHONHASHSEED=0 $(PY) -m derive generated

test: $(STAMP)
	$(PY) -m pytest

bench: $(STAMP)
	cd bench && ../$(PY) run.py && ../$(PY) bench_sweep.py

# Peak memory of every command on the options that used to make it grow, each under 500 MB
# (bench/memory.py, docs/reliability.md; about an hour, mostly drawing the 300 s run's frames).
memory: $(STAMP)
	cd bench && ../$(PY) memory.py

tables: $(STAMP)
	cd bench && ../$(PY) tables.py && ../$(PY) stiffness.py

# The controllers on the industrial Delta, condition by condition (docs/real-robot.md).
real-robot: $(STAMP)
	cd bench && ../$(PY) real_robot.py

# Base parameters, excitation, identification accuracy and the identified model in CTC (docs/identification.md).
identification: $(STAMP)
	cd bench && ../$(PY) identification.py

# The adaptive CTC against the paper's controllers, with a payload appearing mid-run (docs/identification.md).
adaptive: $(STAMP)
	cd bench && ../$(PY) adaptive.py

# Pick-and-place cycle times by method, and the controllers tracking a planned cycle (docs/planning.md).
planning: $(STAMP)
	cd bench && ../$(PY) planning.py

lint: $(STAMP)
	$(VENV)/bin/ruff check derive deltactl tests bench tools

# Deliberate bugs the tests must catch, each in a scratch copy (tools/mutate.py; not part of `make test`).
mutate: $(STAMP)
	$(PY) tools/mutate.py

example: $(STAMP)
	$(MAKE) -C examples

# --- The C library: `make lib` (build/lib), `make install PREFIX=dir` --------------------
# Both precisions from the one generated C file: double, and float (-Dcasadi_real=float).
# Shared libraries are versioned: libdeltactl_model.so.$(VERSION), soname .so.$(SOVERSION).
VERSION := $(shell sed -n 's/^version = "\(.*\)"/\1/p' pyproject.toml)
SOVERSION := $(firstword $(subst ., ,$(VERSION)))
LIB_CFLAGS := -O3 -fPIC -std=c99 -pedantic -Wall -Wextra -Werror -fvisibility=hidden -DGCC_HASCLASSVISIBILITY \
  -fstack-usage
LIBNAMES := deltactl_model deltactl_model_f32
PREFIX ?= /usr/local
DESTDIR ?=
DEST = $(DESTDIR)$(abspath $(PREFIX))
LIBS_BUILT := $(foreach n,$(LIBNAMES),build/lib/lib$(n).a build/lib/lib$(n).so.$(VERSION) build/lib/lib$(n).so)

lib: $(LIBS_BUILT)

build/obj/deltactl_model.o: generated/deltactl_model.c generated/deltactl_model.h Makefile
	@mkdir -p build/obj
	$(CC) $(LIB_CFLAGS) -c generated/deltactl_model.c -o $@

build/obj/deltactl_model_f32.o: generated/deltactl_model.c generated/deltactl_model.h Makefile
	@mkdir -p build/obj
	$(CC) $(LIB_CFLAGS) -Dcasadi_real=float -c generated/deltactl_model.c -o $@

build/lib/lib%.a: build/obj/%.o
	@mkdir -p build/lib
	rm -f $@ && ar rcD $@ $<

build/lib/lib%.so.$(VERSION): build/obj/%.o
	@mkdir -p build/lib
	$(CC) -shared -Wl,-soname,lib$*.so.$(SOVERSION) -Wl,--no-undefined $< -lm -o $@

build/lib/lib%.so: build/lib/lib%.so.$(VERSION)
	ln -sf lib$*.so.$(VERSION) build/lib/lib$*.so.$(SOVERSION)
	ln -sf lib$*.so.$(SOVERSION) $@

install: lib
	install -d $(DEST)/include $(DEST)/lib/pkgconfig $(DEST)/lib/cmake/deltactl_model
	install -m 644 generated/deltactl_model.h $(DEST)/include/
	for n in $(LIBNAMES); do \
	  install -m 644 build/lib/lib$$n.a $(DEST)/lib/ && \
	  install -m 755 build/lib/lib$$n.so.$(VERSION) $(DEST)/lib/ && \
	  ln -sf lib$$n.so.$(VERSION) $(DEST)/lib/lib$$n.so.$(SOVERSION) && \
	  ln -sf lib$$n.so.$(SOVERSION) $(DEST)/lib/lib$$n.so && \
	  sed -e 's|@PREFIX@|$(abspath $(PREFIX))|' -e 's|@VERSION@|$(VERSION)|' \
	    examples/package/$$n.pc.in > $(DEST)/lib/pkgconfig/$$n.pc || exit 1; \
	done
	sed -e 's|@VERSION@|$(VERSION)|' -e 's|@SOVERSION@|$(SOVERSION)|' \
	  examples/package/deltactl_modelConfig.cmake.in > $(DEST)/lib/cmake/deltactl_model/deltactl_modelConfig.cmake
	sed -e 's|@VERSION@|$(VERSION)|' examples/package/deltactl_modelConfigVersion.cmake.in \
	  > $(DEST)/lib/cmake/deltactl_model/deltactl_modelConfigVersion.cmake
	@echo "installed deltactl_model $(VERSION) into $(DEST)"

# Install into build/install, build the C consumers there, and measure: heap calls inside every
# model call (LD_PRELOAD counter, then valgrind), and the C control loop's time per control step.
c-check:
	$(MAKE) install PREFIX=build/install
	@mkdir -p build/examples
	$(MAKE) -C examples installed PREFIX=../build/install OUT_DIR=../build/examples
	LD_PRELOAD=$(abspath build/examples/libcount_alloc.so) build/examples/no_heap
	@if command -v valgrind >/dev/null; then valgrind -q --error-exitcode=1 build/examples/no_heap --no-stack >/dev/null \
	  && echo "valgrind: no invalid read or write in arrays of exactly the stated work sizes"; fi
	build/examples/dynamics
	build/examples/ctc_loop --out build/examples/ctc_loop.csv

clean:
	rm -rf $(VENV) results build *.egg-info .pytest_cache .hypothesis
