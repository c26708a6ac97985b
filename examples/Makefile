# The C examples: `make` here (or `make example` at the top) builds mass_matrix from the generated
# C directly; `make installed PREFIX=dir` builds the consumers of an installed library
# (`make install PREFIX=dir` at the top first) through pkg-config, into OUT_DIR (default .).
# The same consumers build with CMake: see CMakeLists.txt.
CC ?= cc
CFLAGS ?= -O2
STRICT := -std=c99 -pedantic -Wall -Wextra -Werror
GENERATED := ../generated
OUT ?= mass_matrix

.PHONY: all run clean installed

all: $(OUT)

# mass_matrix calls one function, defined in the robot unit: that unit is all it compiles.
$(OUT): mass_matrix.c $(GENERATED)/deltactl_model_robot.c $(GENERATED)/deltactl_model.h
	$(CC) $(CFLAGS) $(STRICT) -I$(GENERATED) mass_matrix.c $(GENERATED)/deltactl_model_robot.c -lm -o $(OUT)

run: $(OUT)
	$(abspath $(OUT))

# --- consumers of the installed library ---------------------------------------------------
PREFIX ?= ../build/install
OUT_DIR ?= .
PC = PKG_CONFIG_PATH=$(abspath $(PREFIX))/lib/pkgconfig pkg-config
INSTALLED := $(addprefix $(OUT_DIR)/,dynamics dynamics_f32 ctc_loop no_heap libcount_alloc.so)

installed: $(INSTALLED)

$(OUT_DIR)/dynamics: dynamics.c
	$(CC) $(CFLAGS) $(STRICT) $$($(PC) --cflags deltactl_model) dynamics.c \
	  $$($(PC) --libs deltactl_model) -o $@

$(OUT_DIR)/dynamics_f32: dynamics.c
	$(CC) $(CFLAGS) $(STRICT) $$($(PC) --cflags deltactl_model_f32) dynamics.c \
	  $$($(PC) --libs deltactl_model_f32) -o $@

# The control loop links the static library (no shared-library calls in the timed loop).
$(OUT_DIR)/ctc_loop: ctc_loop.c
	$(CC) $(CFLAGS) $(STRICT) $$($(PC) --cflags deltactl_model) ctc_loop.c \
	  $$($(PC) --variable=libdir deltactl_model)/libdeltactl_model.a -lm -o $@

$(OUT_DIR)/no_heap: no_heap.c
	$(CC) $(CFLAGS) $(STRICT) $$($(PC) --cflags deltactl_model) no_heap.c \
	  $$($(PC) --libs deltactl_model) -pthread -o $@

$(OUT_DIR)/libcount_alloc.so: count_alloc.c
	$(CC) -O2 -fPIC -shared -Wall -Wextra -Werror count_alloc.c -o $@

clean:
	rm -f mass_matrix dynamics dynamics_f32 ctc_loop no_heap libcount_alloc.so
