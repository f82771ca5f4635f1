# nervesim — one Makefile for build, tests, verification, benchmarks.
# ---- options -------------------------------------------------------------------------
OPENMP   ?= 1
MPI      ?= auto
DEBUG    ?= 0
SANITIZE ?= 0
PROFILE  ?= 0
# ---------------------------------------------------------------------------------------

ifeq ($(origin CC),default)
  CC = gcc
endif
PYTHON  ?= /usr/bin/python3
THREADS ?= 2

ifeq ($(SANITIZE),1)
  BUILD ?= build/san
else ifeq ($(DEBUG),1)
  BUILD ?= build/debug
else ifeq ($(PROFILE),1)
  BUILD ?= build/prof
else
  BUILD ?= build
endif

# Library flags from pkg-config, a clear message if missing. They are looked up when a recipe
# first needs them, not when make reads this file, so that `make deps run` on a machine
# without the libraries builds with the flags of the packages `deps` has just installed.
PKGS := hdf5-serial gsl inih
define pkg_flags
$(if $(shell pkg-config --exists $(1) 2>/dev/null && echo y),$(shell pkg-config --$(2) $(1)),)
endef
PKG_CPPFLAGS = $(eval PKG_CPPFLAGS := $(foreach p,$(PKGS) cmocka,$(call pkg_flags,$(p),cflags)))$(PKG_CPPFLAGS)
# The outputs' dimension scales need HDF5's high-level library (H5DS), which the hdf5-serial
# module does not list: -lhdf5_hl goes before -lhdf5 (Debian: libhdf5_serial_hl, in libhdf5-dev).
HDF5_HL = -lhdf5_hl
PKG_LIBS = $(eval PKG_LIBS := $(patsubst -lhdf5,$(HDF5_HL) -lhdf5,$(foreach p,$(PKGS),$(call pkg_flags,$(p),libs))))$(PKG_LIBS)
TEST_LIBS = $(eval TEST_LIBS := $(call pkg_flags,cmocka,libs))$(TEST_LIBS)

CPPFLAGS += -Iinclude $(PKG_CPPFLAGS) -MMD -MP
LDLIBS   += $(PKG_LIBS) -lm

# MPI for `mpirun -n N nervesim sweep` (docs/sweeps.md): MPI=auto uses OpenMPI when pkg-config
# knows ompi-c (looked up when first needed, as above), MPI=1 requires it, MPI=0 builds the
# stub. Only src/sweep_mpi.c includes mpi.h; it is rebuilt when the choice changes.
MPI_ON = $(eval MPI_ON := $(if $(filter 1,$(MPI)),y,$(if $(filter auto,$(MPI)),$(call pkg_flags,ompi-c,modversion))))$(MPI_ON)
MPI_CPPFLAGS = $(if $(MPI_ON),-DNS_HAVE_MPI $(shell pkg-config --cflags ompi-c))
LDLIBS += $(if $(MPI_ON),$(shell pkg-config --libs ompi-c))

CSTD    = -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE
WARN    = -Wall -Wextra -Wshadow -Wno-unknown-pragmas
CFLAGS ?= -O3 -march=native
CFLAGS += $(CSTD) $(WARN) -fopenmp-simd -fno-omit-frame-pointer -g
ifeq ($(OPENMP),1)
  CFLAGS  += -fopenmp
  LDFLAGS += -fopenmp
endif
ifeq ($(DEBUG),1)
  CFLAGS := $(filter-out -O3,$(CFLAGS)) -O0 -g3
endif
ifeq ($(SANITIZE),1)
  CFLAGS  := $(filter-out -O3,$(CFLAGS)) -O1 -fsanitize=address,undefined -fno-sanitize-recover=undefined
  LDFLAGS += -fsanitize=address,undefined
endif
ifeq ($(PROFILE),1)
  CPPFLAGS += -DNS_PROFILE=1
  CFLAGS   += -pg
  LDFLAGS  += -pg
endif
# Translation units named *_fast.c may use fast-math (vectorised exp from libmvec);
# each has a strict twin checked against it in the tests.
FASTMATH = -ffast-math -fno-finite-math-only

LIB_SRC  := $(filter-out src/main.c,$(wildcard src/*.c src/*/*.c)) $(wildcard kernels/*.c)
LIB_OBJ  := $(patsubst %.c,$(BUILD)/%.o,$(LIB_SRC))
LIB      := $(BUILD)/libnervesim.a
BIN      := $(BUILD)/nervesim
TEST_SRC := $(wildcard tests/test_*.c)
TEST_BIN := $(patsubst tests/%.c,$(BUILD)/tests/%,$(TEST_SRC))
BENCH_SRC:= $(wildcard perf/bench/bench_*.c)
BENCH_BIN:= $(patsubst perf/bench/%.c,$(BUILD)/perf/bench/%,$(BENCH_SRC))

.PHONY: install uninstall FORCE ccx-compare paper-checks all check verify bench run deps format clean tidy info depcheck docs fuzz fuzz-cli fuzz-ckpt fuzz-sweep soak workprecision wp-coupling memcheck calibrate
.SECONDARY:

all: depcheck $(BIN)

# `make deps X`: every other goal waits for deps (also under -j).
depcheck: $(if $(filter deps,$(MAKECMDGOALS)),deps)
	@missing=""; for p in $(PKGS) cmocka; do pkg-config --exists $$p 2>/dev/null || missing="$$missing $$p"; done; \
	 if [ -n "$$missing" ]; then echo "nervesim: missing libraries (pkg-config):$$missing"; \
	 echo "  install them with: make deps   (as root, or: sudo apt-get install -y $(DEBIAN_PKGS))"; exit 1; fi

$(BUILD)/%.o: %.c Makefile | depcheck
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(CFLAGS) $(if $(filter %_fast.c,$<),$(FASTMATH)) -c $< -o $@

$(BUILD)/src/sweep_mpi.o: CPPFLAGS += $(MPI_CPPFLAGS)
$(BUILD)/src/sweep_mpi.o: $(BUILD)/mpi.flags
$(BUILD)/mpi.flags: FORCE | depcheck
	@mkdir -p $(dir $@); echo '$(MPI_CPPFLAGS)' | cmp -s - $@ || echo '$(MPI_CPPFLAGS)' >$@
# nervesim --version names the commit (git describe; "unknown" outside a git checkout). Only
# cli.o sees it, so every other object is the same from commit to commit; the stamp rebuilds
# cli.o when the string changes.
NS_GIT_COMMIT := $(shell test -e .git && git describe --always --dirty 2>/dev/null || echo unknown)
$(BUILD)/src/cli.o: CPPFLAGS += -DNS_GIT_COMMIT='"$(NS_GIT_COMMIT)"'
$(BUILD)/src/cli.o: $(BUILD)/commit.stamp
$(BUILD)/commit.stamp: FORCE
	@mkdir -p $(@D); echo '$(NS_GIT_COMMIT)' | cmp -s - $@ || echo '$(NS_GIT_COMMIT)' >$@
FORCE:

$(LIB): $(LIB_OBJ)
	@mkdir -p $(dir $@)
	@rm -f $@
	$(AR) rcs $@ $^

$(BIN): $(BUILD)/src/main.o $(LIB)
	$(CC) $(LDFLAGS) $^ $(LDLIBS) -o $@

$(BUILD)/tests/%: $(BUILD)/tests/%.o $(LIB)
	$(CC) $(LDFLAGS) $^ $(TEST_LIBS) $(LDLIBS) -lgsl -o $@

$(BUILD)/perf/bench/%: $(BUILD)/perf/bench/%.o $(LIB)
	$(CC) $(LDFLAGS) $^ $(LDLIBS) -o $@

# The suite CI runs: every tests/test_*.c program plus the CLI tests, one line each, a total.
check: depcheck $(BIN) $(TEST_BIN)
	@OMP_NUM_THREADS=$(THREADS) BUILD=$(BUILD) PYTHON=$(PYTHON) bash tests/run.sh $(TEST_BIN)

# Slow verification (by hand): fine-resolution convergence, reference comparisons.
verify: depcheck $(BIN) $(TEST_BIN)
	@OMP_NUM_THREADS=$(THREADS) BUILD=$(BUILD) PYTHON=$(PYTHON) NS_VERIFY=1 bash tests/run.sh $(TEST_BIN)
	NS_REQUIRE_MPI=1 bash tests/cli_sweep_mpi.sh $(BIN)
	$(MAKE) fuzz FUZZ_SECONDS=$(FUZZ_SECONDS)
	$(MAKE) fuzz-cli FUZZ_SECONDS=$(FUZZ_SECONDS)
	$(MAKE) fuzz-ckpt FUZZ_SECONDS=$(FUZZ_SECONDS)
	$(MAKE) fuzz-sweep FUZZ_SECONDS=$(FUZZ_SECONDS)
	$(MAKE) memcheck
	$(MAKE) soak
	$(MAKE) paper-checks
	$(MAKE) ccx-compare

# Explicit dynamics like-with-like against CalculiX (a reference, not a dependency: installs
# calculix-ccx if missing and apt-get can; docs/dynamics-verification.md). ~10-20 min.
ccx-compare: depcheck $(BIN)
	@command -v ccx >/dev/null || apt-get install -y calculix-ccx >/dev/null 2>&1 || true
	@$(PYTHON) tools/ccx_compare.py $(BIN); rc=$$?; [ $$rc = 77 ] || exit $$rc

# The paper's 56-scene study (resumable: finished scenes are kept) and the checks of
# tools/paper_checks.py on its outputs; about 10 minutes on 2 cores when nothing is finished.
paper-checks: depcheck $(BIN)
	$(BIN) sweep scenes/paper/study.ini -j 2 --threads 1
	$(PYTHON) tools/paper_checks.py out/paper

# Least-squares fits of the parameters the paper leaves open to its numbers, one per spec in
# calibration/ (docs/calibration.md); runs cached in $(BUILD)/calib; writes docs/calibration/.
calibrate: depcheck $(BIN)
	@for s in calibration/*.ini; do $(PYTHON) tools/calibrate.py $$s --bin $(BIN) --work $(BUILD)/calib || exit 1; done

# valgrind memcheck on a small coupled scene (load, action potential, piezo re-solves). Built
# without AVX-512 (valgrind 3.19 cannot decode it) into build/vg; part of verify.
memcheck: depcheck
	$(MAKE) BUILD=build/vg CFLAGS="-O1 -g -march=x86-64-v3" build/vg/nervesim
	valgrind --error-exitcode=9 --leak-check=full --errors-for-leak-kinds=definite \
	  build/vg/nervesim run scenes/paper/small_un_s5_ac0.ini --set scene.t_end_ms=2.5 \
	  --set load.on_ms=1 --set stimulus.start_ms=1.2 --set grid.hz_um=2 --threads 1 --quiet \
	  -o build/vg/memcheck.h5 --force

bench: depcheck $(BIN) $(BENCH_BIN)
	@BUILD=$(BUILD) PYTHON=$(PYTHON) bash perf/bench/run.sh $(BENCH_BIN)

# Work-precision study of the electrical knobs (dt, gate scheme, cable method, current
# coupling, fast kernels; the cable methods on myelinated fibres: wp_myelinated.py, 5 min):
# about 40 min on 1 core, resumable (runs kept in $(BUILD)/wp); writes
# perf/results/workprecision.csv, perf/results/wp_<scene>.png and
# docs/studies/work-precision.md. Not part of check.
# WP_ARGS="--legacy-from perf/results/workprecision_20261212.csv" carries the first study's
# rows for the knobs it alone covered instead of re-running them (about 15 min).
workprecision: depcheck $(BIN)
	OMP_NUM_THREADS=1 $(PYTHON) tools/workprecision.py --bin $(BIN) --work $(BUILD)/wp --out perf/results --md-out docs/studies $(WP_ARGS)
	OMP_NUM_THREADS=1 $(PYTHON) tools/wp_myelinated.py --bin $(BIN) --work $(BUILD)/wp_my --out perf/results --md-out docs/studies

# Work-precision of the coupled scenes' knobs (grids, membrane step, nu, tol_force, piezo_tol,
# mass scaling on a dynamic scene): about 35 CPU min on 1 core per run (-j 2), resumable (runs
# kept in $(BUILD)/wp_coupling, a 60 CPU-min budget); writes perf/results/wp_coupling.csv,
# perf/results/wp_coupling_<scene>.png and docs/studies/wp-coupling.md. Not part of check.
# WPC_ARGS="--cable-method cn" runs the study with another cable method (outputs suffixed).
wp-coupling: depcheck $(BIN)
	OMP_NUM_THREADS=1 $(PYTHON) tools/wp_coupling.py --bin $(BIN) --work $(BUILD)/wp_coupling --out perf/results --md-out docs/studies $(WPC_ARGS)

run: all
	@mkdir -p out
	$(BIN) run scenes/default.ini -o out/default.h5 --force
	$(BIN) report out/default.h5
	@# under sudo, give build/ and out/ back to the user who typed the command
	@if [ -n "$${SUDO_UID:-}" ]; then chown -R "$$SUDO_UID:$${SUDO_GID:-$$SUDO_UID}" build out; fi

DEBIAN_PKGS = build-essential pkg-config libhdf5-dev hdf5-tools libgsl-dev libinih-dev \
              libcmocka-dev python3-matplotlib python3-h5py python3-numpy python3-scipy \
              libopenmpi-dev openmpi-bin
deps:
	@if [ "$$(id -u)" != 0 ]; then \
	  echo "nervesim: make deps installs Debian packages and needs root: sudo make deps (then make run)"; \
	  echo "  or: sudo apt-get install -y $(DEBIAN_PKGS)"; exit 1; fi
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(DEBIAN_PKGS)

# Coverage-guided fuzzing of the scene parser and geometry (clang + libFuzzer, ASan, UBSan).
# Crashes land in build/fuzz/ and become tests/bad_scenes or tests/fuzz/corpus entries.
# UBSAN_OPTIONS=halt_on_error=1 for every target: the builds keep UBSan recoverable, and with
# -close_fd_mask=3 a report that did not stop the run would not even be seen.
FUZZ_SECONDS ?= 60
FUZZ_SRC = tests/fuzz/fuzz_scene.c src/scene.c src/scene_keys.c src/scene_validate.c src/scene_print.c src/geometry.c \
           src/geometry_mesh.c src/grid.c src/common.c
fuzz:
	@mkdir -p build/fuzz/corpus
	clang -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -g -O1 -Iinclude \
	  -fsanitize=fuzzer,address,undefined $(FUZZ_SRC) -linih -lm -o build/fuzz/fuzz_scene
	cd build/fuzz && UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 ./fuzz_scene -max_total_time=$(FUZZ_SECONDS) -max_len=4096 \
	  -timeout=10 corpus ../../tests/fuzz/corpus

# The command line (tests/fuzz/fuzz_cli.c: argv words, one per line, through cli_parse and
# the commands' side-effect-free parts, in a temporary directory). Every library source with
# clang, no OpenMP; stdout/stderr of the target closed (-close_fd_mask=3), crash reports kept.
# New inputs land in build/fuzz/cli_corpus; the ones that found bugs go to tests/fuzz/cli_corpus,
# which tests/test_fuzz_replay.c replays in `make check`.
FUZZ_CLI_SRC = tests/fuzz/fuzz_cli.c $(LIB_SRC)
FUZZ_CLI_LIBS = $(PKG_LIBS) -lm
fuzz-cli: depcheck
	@mkdir -p build/fuzz/cli_corpus
	clang -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -g -O1 -Wno-unknown-pragmas \
	  $(filter-out -MMD -MP,$(CPPFLAGS)) -fsanitize=fuzzer,address,undefined \
	  $(FUZZ_CLI_SRC) $(FUZZ_CLI_LIBS) -o build/fuzz/fuzz_cli
	cd build/fuzz && UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 ./fuzz_cli -max_total_time=$(FUZZ_SECONDS) -max_len=2048 -timeout=20 \
	  -close_fd_mask=3 -artifact_prefix=$(CURDIR)/build/fuzz/ -dict=../../tests/fuzz/cli.dict \
	  cli_corpus ../../tests/fuzz/cli_corpus

# The sweep file (tests/fuzz/fuzz_sweep.c: the input as a sweep file through cmd_sweep_check,
# the part of `sweep` before anything runs). New inputs in build/fuzz/sweep_corpus, the ones
# that found bugs in tests/fuzz/sweep_corpus (replayed by tests/test_fuzz_replay.c).
fuzz-sweep: depcheck build/fuzz/fuzz_sweep
	@mkdir -p build/fuzz/sweep_corpus
	cd build/fuzz && UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 ./fuzz_sweep -max_total_time=$(FUZZ_SECONDS) -max_len=4096 -timeout=20 \
	  -close_fd_mask=3 -artifact_prefix=$(CURDIR)/build/fuzz/sweep- -dict=../../tests/fuzz/sweep.dict \
	  sweep_corpus ../../tests/fuzz/sweep_corpus

# The checkpoint reader (tests/fuzz/fuzz_ckpt.c: the input as a checkpoint file through
# `run --resume` in-process: ckpt_open_read, its scene, the state tables and the checksum,
# one step, the stop checkpoint). Seeds: real checkpoints of scenes/bundle_electrical.ini in
# tests/fuzz/ckpt_corpus; new inputs in build/fuzz/ckpt_corpus.
fuzz-ckpt: depcheck build/fuzz/fuzz_ckpt
	@mkdir -p build/fuzz/ckpt_corpus
	cd build/fuzz && UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 ./fuzz_ckpt -max_total_time=$(FUZZ_SECONDS) -max_len=1048576 -timeout=30 \
	  -rss_limit_mb=4096 -close_fd_mask=3 -artifact_prefix=$(CURDIR)/build/fuzz/ckpt- \
	  ckpt_corpus ../../tests/fuzz/ckpt_corpus
# The library-wide fuzz targets (sweep file, checkpoint reader): every library source with
# clang, rebuilt only when a source or header changed.
build/fuzz/fuzz_sweep build/fuzz/fuzz_ckpt: build/fuzz/fuzz_%: tests/fuzz/fuzz_%.c $(LIB_SRC) \
    $(wildcard src/*.h src/*/*.h include/nervesim/*.h)
	@mkdir -p build/fuzz
	clang -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -g -O1 -Wno-unknown-pragmas \
	  $(filter-out -MMD -MP,$(CPPFLAGS)) -fsanitize=fuzzer,address,undefined \
	  $< $(LIB_SRC) $(FUZZ_CLI_LIBS) -o $@

# Kill-and-resume soak (tools/soak.sh): the electrical bundle and a short coupled scene, each
# killed SOAK_N times at random moments (SIGKILL, SIGTERM, SIGHUP in rotation), resumed from
# the last checkpoint until complete, every output h5diff'ed against an uninterrupted run.
# About 10 minutes on 2 cores at the default 50 kills per scene. Part of verify.
SOAK_N ?= 50
SOAK_SIGNALS ?= KILL TERM HUP
soak: depcheck $(BIN)
	NERVESIM=$(BIN) bash tools/soak.sh $(SOAK_N) "$(SOAK_SIGNALS)"

# ---- install -----------------------------------------------------------------------------
# make install [PREFIX=/usr/local] [DESTDIR=]: the program, the static library, the public
# headers (include/nervesim/, kernels/ included), nervesim.pc for pkg-config and the man page
# generated from the program's --help (tools/man_page.py). make uninstall removes exactly those.
PREFIX ?= /usr/local
BINDIR  = $(PREFIX)/bin
LIBDIR  = $(PREFIX)/lib
INCDIR  = $(PREFIX)/include
MANDIR  = $(PREFIX)/share/man/man1
PCDIR   = $(LIBDIR)/pkgconfig
NS_VERSION_NUM = $(shell sed -n 's/^\#define NS_VERSION "\([^"]*\)".*/\1/p' include/nervesim/common.h)
PUB_HDR = $(wildcard include/nervesim/*.h)
KER_HDR = $(wildcard include/nervesim/kernels/*.h)

$(BUILD)/nervesim.1: $(BIN) tools/man_page.py
	$(PYTHON) tools/man_page.py $(BIN) -o $@ --date "$$(git log -1 --format=%cs 2>/dev/null || date +%F)"

# Libs carry every library a program linking the static libnervesim.a needs (and the
# sanitizers for a SANITIZE=1 library); Cflags the HDF5 include directory, since nervesim/io.h
# includes hdf5.h. Rewritten on every install: PREFIX may differ from the last one.
$(BUILD)/nervesim.pc: FORCE | depcheck
	@mkdir -p $(dir $@)
	@printf '%s\n' 'prefix=$(PREFIX)' 'exec_prefix=$${prefix}' 'libdir=$${exec_prefix}/lib' \
	  'includedir=$${prefix}/include' '' 'Name: nervesim' \
	  'Description: coupled electro-mechanical simulation of nerve bundles under injury' \
	  'Version: $(NS_VERSION_NUM)' \
	  'Cflags: -I$${includedir} $(strip $(foreach p,$(PKGS),$(call pkg_flags,$(p),cflags)))' \
	  'Libs: -L$${libdir} -lnervesim $(strip $(PKG_LIBS)) -lm $(if $(filter 1,$(OPENMP)),-fopenmp) $(filter -fsanitize=%,$(LDFLAGS))' >$@.tmp
	@mv $@.tmp $@

install: all $(LIB) $(BUILD)/nervesim.1 $(BUILD)/nervesim.pc
	install -d $(DESTDIR)$(BINDIR) $(DESTDIR)$(LIBDIR) $(DESTDIR)$(PCDIR) $(DESTDIR)$(MANDIR) \
	  $(DESTDIR)$(INCDIR)/nervesim/kernels
	install -m 755 $(BIN) $(DESTDIR)$(BINDIR)/nervesim
	install -m 644 $(LIB) $(DESTDIR)$(LIBDIR)/libnervesim.a
	install -m 644 $(PUB_HDR) $(DESTDIR)$(INCDIR)/nervesim/
	install -m 644 $(KER_HDR) $(DESTDIR)$(INCDIR)/nervesim/kernels/
	install -m 644 $(BUILD)/nervesim.pc $(DESTDIR)$(PCDIR)/nervesim.pc
	install -m 644 $(BUILD)/nervesim.1 $(DESTDIR)$(MANDIR)/nervesim.1

uninstall:
	rm -f $(DESTDIR)$(BINDIR)/nervesim $(DESTDIR)$(LIBDIR)/libnervesim.a \
	  $(DESTDIR)$(PCDIR)/nervesim.pc $(DESTDIR)$(MANDIR)/nervesim.1 \
	  $(addprefix $(DESTDIR)$(INCDIR)/nervesim/,$(notdir $(PUB_HDR))) \
	  $(addprefix $(DESTDIR)$(INCDIR)/nervesim/kernels/,$(notdir $(KER_HDR)))
	rmdir $(DESTDIR)$(INCDIR)/nervesim/kernels $(DESTDIR)$(INCDIR)/nervesim 2>/dev/null || true


# Regenerate the scene key reference docs/keys.md from the schema (tests/cli_basic.sh checks
# that they agree).
docs: $(BIN)
	@$(PYTHON) tools/keys_doc.py docs/keys.md $(BIN)

format:
	clang-format -i $(wildcard src/*.c src/*.h kernels/*.c include/nervesim/*.h tests/*.c perf/bench/*.c)

tidy:
	clang-tidy $(LIB_SRC) src/main.c -- $(CPPFLAGS) $(CSTD)

info:
	@echo "BUILD=$(BUILD) CC=$(CC)"; echo "CFLAGS=$(CFLAGS)"; echo "LDLIBS=$(LDLIBS)"

clean:
	rm -rf build out

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)
