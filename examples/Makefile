# Build the standalone C example against the generated model: `make` here, or `make example` at the top.
CC ?= cc
CFLAGS ?= -O2
STRICT := -Wall -Wextra -Werror
GENERATED := ../generated
OUT ?= mass_matrix

.PHONY: all run clean

all: $(OUT)

$(OUT): mass_matrix.c $(GENERATED)/deltactl_model.c $(GENERATED)/deltactl_model.h
	$(CC) $(CFLAGS) $(STRICT) -I$(GENERATED) mass_matrix.c $(GENERATED)/deltactl_model.c -lm -o $(OUT)

run: $(OUT)
	$(abspath $(OUT))

clean:
	rm -f mass_matrix
