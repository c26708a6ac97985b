# deltactl: `make study` runs the paper's comparison, `make test` runs the tests.
# Each target creates .venv and installs what it needs on first use.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: study derive test bench tables real-robot identification adaptive planning workflow lint clean example lib \
  install c-check mutate lock model model-derivatives memory lockstep
JOBS := $(shell nproc 2>/dev/null || echo 2)
# Every compile runs through deltactl's compile cache, shared by the machine's checkouts
# (tools/cached_cc.py, docs/speed.md): a unit another clone compiled is copied in milliseconds.
# Python without site (-S): the helper needs only the standard library.  Relative paths in the
# top folder's rules (the commands name no checkout); DELTACTL_COMPILE_CACHE=off compiles everything.
TOP := $(dir $(realpath $(firstword $(MAKEFILE_LIST))))
CACHED_PY = $(firstword $(wildcard $(PY)) $(PYTHON))
CACHED_CC = $(CACHED_PY) -S $(if $(wildcard tools/cached_cc.py),tools/cached_cc.py,$(TOP)tools/cached_cc.py)
CACHED_CC_ABS = $(abspath $(CACHED_PY)) -S $(TOP)tools/cached_cc.py
.SECONDEXPANSION:

# Every install takes the exact versions of constraints.txt, the ones the documented figures come from.
# uv (itself locked there) installs them in seconds, linking the wheels from its cache (~/.cache/uv,
# UV_CACHE_DIR) into each checkout's venv; pip takes about a minute per venv.  If uv cannot be had or
# cannot reach its index (uv reads no pip.conf), the install says so and uses pip; INSTALLER=pip forces it.
INSTALLER ?= uv
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	@if [ "$(INSTALLER)" = uv ] && $(PY) -m pip install --quiet -c constraints.txt uv \
	  && $(VENV)/bin/uv pip install --quiet --compile-bytecode --python $(PY) -c constraints.txt -e '.[derive,test]' pip; then :; \
	else \
	  echo "installing the locked packages with pip (about a minute)" >&2; \
	  $(PY) -m pip install --quiet -c constraints.txt pip \
	  && $(PY) -m pip install --quiet -c constraints.txt -e '.[derive,test]'; \
	fi
	touch $(STAMP)
	$(MAKE) --no-print-directory -j$(JOBS) model

# The deliberate upgrade: rebuild constraints.txt from a fresh environment with the newest releases
# (then rerun the figure targets, see docs/conventions.md, and commit the lock with the figures).
LOCK_VENV := build/lock-venv
lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(LOCK_VENV)/bin/python -m pip install --quiet -e '.[derive,test]' uv
	{ echo "# The exact versions deltactl's documented figures come from: \`make study\`, \`make test\`"; \
	  echo "# and every figure target install from here; \`make lock\` rebuilds it from a fresh environment"; \
	  echo "# with the newest releases (then rerun the figure targets and commit both)."; \
	  $(LOCK_VENV)/bin/python -c 'import platform; print("# made with Python", platform.python_version())'; \
	  $(LOCK_VENV)/bin/python -m pip freeze --all --exclude-editable; } > constraints.txt.new
	mv constraints.txt.new constraints.txt
	rm -rf $(LOCK_VENV)
	@echo "constraints.txt rebuilt; \`git diff constraints.txt\` shows what moved"

# The compiled model, built at install into build/model (searched before the cache): `make -j`
# compiles the units once (the C library's double objects), the loader links them.
MODEL_STAMP := build/model/.built
model: $(MODEL_STAMP)
$(MODEL_STAMP): generated/manifest.json $$(OBJS_deltactl_model)
	@mkdir -p build/model
	$(PY) -m deltactl.model.prebuild --derivatives --into build/model --objects build/obj
	touch $@
model-derivatives: model

study: $(STAMP) $(MODEL_STAMP)
	$(VENV)/bin/deltactl compare --out results --force
	@echo "results in results/ (comparison.md, comparison.png, one folder per controller)"

derive: $(STAMP)
	PYTHONHASHSEED=0 $(PY) -m derive generated

# Everything the tests load or link is built first, outside their time limits: the C library,
# the model with its derivative code and the lockstep loops (build/model), the C example.  The
# tests then run in $(JOBS) processes (pytest-xdist), a test file to a process, each with one BLAS
# thread (the processes already fill the cores; more threads only contend).  The tests write
# bytecode whatever PYTHONDONTWRITEBYTECODE says: pytest then rewrites each test file's asserts
# once, not in every process (3 s of each process's collection), and deltactl's modules compile once.
test: $(STAMP)
	$(MAKE) --no-print-directory -j$(JOBS) lib model build/examples/mass_matrix
	$(MAKE) --no-print-directory lockstep
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -n $(JOBS) --dist loadfile

# Every controller's lockstep loop (default lanes), compiled beside the model for the tests' caches.
LOCKSTEP_STAMP := build/model/.lockstep
lockstep: $(LOCKSTEP_STAMP)
$(LOCKSTEP_STAMP): $(MODEL_STAMP) generated/deltactl_lockstep.c deltactl/simulation/lockstep.py tools/prebuild_lockstep.py
	$(PY) tools/prebuild_lockstep.py build/model --jobs $(JOBS)
	touch $@

build/examples/mass_matrix: examples/mass_matrix.c generated/deltactl_model_robot.c generated/deltactl_model.h
	@mkdir -p build/examples
	$(MAKE) --no-print-directory -s -C examples CC='$(CACHED_CC_ABS) gcc' OUT=$(abspath $@)

bench: $(STAMP)
	cd bench && ../$(PY) run.py && ../$(PY) bench_sweep.py && ../$(PY) lockstep.py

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

# The adaptive CTC against the paper's controllers, with a payload appearing mid-run, and its tuning grid
# (docs/identification.md).
adaptive: $(STAMP)
	cd bench && ../$(PY) adaptive.py --grid

# Pick-and-place cycle times by method, and the controllers tracking a planned cycle (docs/planning.md).
planning: $(STAMP)
	cd bench && ../$(PY) planning.py

# From a robot's logs to a pick and place: excite, log, identify, plan, track, report (docs/workflow.md).
workflow: $(STAMP)
	cd bench && ../$(PY) workflow.py

lint: $(STAMP)
	$(VENV)/bin/ruff check derive deltactl tests bench tools

# Deliberate bugs the tests must catch, each in a scratch copy (tools/mutate.py; not part of `make test`).
mutate: $(STAMP)
	$(PY) tools/mutate.py

example: $(STAMP)
	$(MAKE) -C examples
	$(PY) examples/optimal_move.py

# --- The C library: `make lib` (build/lib), `make install PREFIX=dir` --------------------
# Both precisions from the generated C units: double, and float (-Dcasadi_real=float); each unit
# is one object, so `make -j` compiles them in parallel (the derivative units at -O0, by their pragmas).
# Shared libraries are versioned: libdeltactl_model.so.$(VERSION), soname .so.$(SOVERSION).
VERSION := $(shell sed -n 's/^version = "\(.*\)"/\1/p' pyproject.toml)
SOVERSION := $(firstword $(subst ., ,$(VERSION)))
LIB_CFLAGS := -O3 -fPIC -std=c99 -pedantic -Wall -Wextra -Werror -fvisibility=hidden -DGCC_HASCLASSVISIBILITY \
  -fstack-usage
LIBNAMES := deltactl_model deltactl_model_f32
PREFIX ?= /usr/local
DESTDIR ?=
LIBS_BUILT := $(foreach n,$(LIBNAMES),build/lib/lib$(n).a build/lib/lib$(n).so.$(VERSION) build/lib/lib$(n).so)
UNITS := $(basename $(notdir $(wildcard generated/deltactl_model_*.c)))
OBJS_deltactl_model := $(UNITS:%=build/obj/%.o)
OBJS_deltactl_model_f32 := $(UNITS:%=build/obj/f32/%.o)

lib: $(LIBS_BUILT)

build/obj/%.o: generated/%.c generated/deltactl_model.h Makefile
	@mkdir -p build/obj
	$(CACHED_CC) $(CC) $(LIB_CFLAGS) -c $< -o $@

build/obj/f32/%.o: generated/%.c generated/deltactl_model.h Makefile
	@mkdir -p build/obj/f32
	$(CACHED_CC) $(CC) $(LIB_CFLAGS) -Dcasadi_real=float -c $< -o $@

# The objects are kept (not intermediate): a rerun of `make lib` compiles only what changed.
.SECONDARY: $(OBJS_deltactl_model) $(OBJS_deltactl_model_f32)
build/lib/lib%.a: $$(OBJS_$$*)
	@mkdir -p build/lib
	rm -f $@ && ar rcD $@ $^

build/lib/lib%.so.$(VERSION): $$(OBJS_$$*)
	@mkdir -p build/lib
	$(CACHED_CC) $(CC) -shared -Wl,-soname,lib$*.so.$(SOVERSION) -Wl,--no-undefined $^ -lm -o $@

build/lib/lib%.so: build/lib/lib%.so.$(VERSION)
	ln -sf lib$*.so.$(VERSION) build/lib/lib$*.so.$(SOVERSION)
	ln -sf lib$*.so.$(SOVERSION) $@

# One shell for the whole rule: PREFIX may hold spaces (quoted everywhere), an empty one is refused.
install: lib
	@test -n '$(strip $(PREFIX))' || { echo "make install: PREFIX is empty; give a folder, e.g. PREFIX=/usr/local" >&2; exit 2; }
	@set -e; p='$(PREFIX)'; case "$$p" in /*) ;; *) p="$$(pwd)/$$p";; esac; d='$(DESTDIR)'"$$p"; \
	install -d "$$d/include" "$$d/lib/pkgconfig" "$$d/lib/cmake/deltactl_model"; \
	install -m 644 generated/deltactl_model.h "$$d/include/"; \
	for n in $(LIBNAMES); do \
	  install -m 644 build/lib/lib$$n.a "$$d/lib/"; \
	  install -m 755 build/lib/lib$$n.so.$(VERSION) "$$d/lib/"; \
	  ln -sf lib$$n.so.$(VERSION) "$$d/lib/lib$$n.so.$(SOVERSION)"; \
	  ln -sf lib$$n.so.$(SOVERSION) "$$d/lib/lib$$n.so"; \
	  sed -e "s|@PREFIX@|$$p|" -e 's|@VERSION@|$(VERSION)|' \
	    examples/package/$$n.pc.in > "$$d/lib/pkgconfig/$$n.pc"; \
	done; \
	sed -e 's|@VERSION@|$(VERSION)|' -e 's|@SOVERSION@|$(SOVERSION)|' \
	  examples/package/deltactl_modelConfig.cmake.in > "$$d/lib/cmake/deltactl_model/deltactl_modelConfig.cmake"; \
	sed -e 's|@VERSION@|$(VERSION)|' examples/package/deltactl_modelConfigVersion.cmake.in \
	  > "$$d/lib/cmake/deltactl_model/deltactl_modelConfigVersion.cmake"; \
	echo "installed deltactl_model $(VERSION) into $$d"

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
