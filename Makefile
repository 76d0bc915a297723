# exo: two commands on a fresh machine.
#   make demo   install what is missing, build, run the demonstration
#   make test   install what is missing, then the whole suite (fmt, clippy, tests)
#   make fuzz   the seeded mutation fuzzers of every reader, 100000 cases each

SHELL := /bin/bash
CARGO ?= cargo
# Debian packages the build and the tests need (system libraries for the
# -sys crates, libclang for bindgen, check_urdf for the URDF round trip,
# OpenBLAS so that MUMPS inside Ipopt does not run on the reference BLAS;
# EGL and Mesa's software OpenGL for MuJoCo's headless renderer, ffmpeg to encode videos).
APT_PACKAGES := coinor-libipopt-dev libmujoco-dev libclang-dev pkg-config \
                liblapack-dev libblas-dev libopenblas0-serial liburdfdom-tools \
                libegl-dev libgl1-mesa-dri ffmpeg
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
OUT ?= out

.PHONY: setup build demo footrolling test fuzz bench test-slurm campaign clean

## setup: install the Debian packages that are missing (only those).
setup:
	@missing=""; \
	for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "setup: installing$$missing"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; \
	else \
	  echo "setup: system packages present"; \
	fi

build: setup
	$(CARGO) build --release --workspace --bins

## demo: build the patient-tailored model and describe it; generate the
## flat-foot gait from scratch (about 8 s), check it, export and plot it;
## walk the committed gait in closed loop on the MuJoCo plant (MCAP log,
## plots, an MP4 video and a GIF of the walk); then the Optimal Planning demonstration (thesis Figures 4.2, 4.6).
demo: build
	mkdir -p $(OUT)/model
	./target/release/exo-opt model problems/atalante/patient.toml -o $(OUT)/model
	./target/release/exo-opt model info $(OUT)/model/atalante_patient.urdf
	./target/release/exo-opt generate problems/flatfoot.toml -o $(OUT)/flatfoot.bin
	./target/release/exo-opt check $(OUT)/flatfoot.bin
	./target/release/exo-opt export $(OUT)/flatfoot.bin --csv $(OUT)/flatfoot-csv
	./target/release/exo-opt plot $(OUT)/flatfoot.bin -o $(OUT)/flatfoot-plots
	./target/release/exo-run play generated/flatfoot.bin --log $(OUT)/play.mcap --plots $(OUT)/play-plots \
	  --video $(OUT)/flatfoot-walk.mp4 --gif $(OUT)/flatfoot-walk.gif
	./target/release/exo-run op-demo --artifact $(OUT)/flatfoot.bin --out $(OUT)/op-demo
	./target/release/exo-run feasible-set --out $(OUT)/feasible-set
	./target/release/exo-run bench op

## footrolling: the foot-rolling gait (thesis §2.2.3) from scratch (about
## 9 s), then warm-started from the flat-foot gait; check and plot it
## (thesis Figures 2.6 right and 2.7); walk the committed one in closed loop.
footrolling: build
	mkdir -p $(OUT)
	./target/release/exo-opt generate problems/footrolling.toml -o $(OUT)/footrolling.bin
	./target/release/exo-opt generate problems/footrolling.toml -o $(OUT)/footrolling-warm.bin \
	  --warm-start generated/flatfoot.bin
	./target/release/exo-opt check $(OUT)/footrolling.bin
	./target/release/exo-opt plot $(OUT)/footrolling.bin -o $(OUT)/footrolling-plots
	./target/release/exo-run play generated/footrolling.bin --log $(OUT)/play-footrolling.mcap \
	  --plots $(OUT)/play-footrolling-plots
## test: formatting, lints, every test of the workspace in release, then
## `exo-opt check` on every committed artifact and the smoke campaign's bytes with the shipped
## exo-run (one process against three merged shards). The shipped binaries are built as
## `make build` builds them; the workspace asks for the features the tests' dependencies turn
## on (Cargo.toml), so that build reuses the test build's dependencies.
test: setup
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets --release -- -D warnings
	$(CARGO) test --workspace --release
	$(CARGO) build --release --workspace --bins
	@for f in generated/*.bin; do \
	  if [ -e "$$f" ]; then ./target/release/exo-opt check "$$f" || exit 1; fi; \
	done
	./scripts/check-campaign-bytes.sh

## fuzz: the seeded mutation fuzzers (the fuzz_* tests; `make test` runs them with
## their short default counts) at FUZZ_CASES cases per target, seed FUZZ_SEED
## (docs/fuzzing.md: what they check, how to replay a failing input).
FUZZ_CASES ?= 100000
FUZZ_SEED ?= 1
FUZZ_TESTS := -p exo-model --test fuzz_artifact --test fuzz_urdf --test fuzz_patient \
              -p exo-opt --test fuzz_problem -p exo-run --test fuzz_toml
fuzz: setup
	EXO_FUZZ_CASES=$(FUZZ_CASES) EXO_FUZZ_SEED=$(FUZZ_SEED) \
	  $(CARGO) test --release $(FUZZ_TESTS) -- --nocapture --test-threads 1 fuzz

## bench: the rigid-body algorithms (criterion), the flat-foot and foot-rolling solves, the OP
## query, the controller tick and the SoT solver.
bench: build
	$(CARGO) bench -p exo-model --bench dynamics
	./target/release/exo-opt bench problems/flatfoot.toml --runs 3
	./target/release/exo-opt bench problems/footrolling.toml --runs 3
	./target/release/exo-run bench op
	./target/release/exo-run bench tick
	./target/release/exo-run bench sot

## test-slurm: Debian's slurm-wlm and munge (installed if missing), a single-node Slurm on
## localhost, the smoke campaign as an array job and its merge, compared with the
## single-process run byte for byte (scripts/test-slurm.sh; needs root or sudo).
test-slurm: build
	@for p in slurm-wlm munge; do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "test-slurm: installing$$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; \
	fi
	$(SUDO) env EXO_RUN=$(CURDIR)/target/release/exo-run CAMPAIGN=$(CURDIR)/problems/campaigns/smoke.toml \
	  ./scripts/test-slurm.sh

## campaign: the thesis' Fig. 4.7 campaign (TR against OP, about 2900 walks) into $(OUT)/figure_4_7.
campaign: build
	./target/release/exo-run campaign problems/campaigns/figure_4_7.toml -o $(OUT)/figure_4_7 --resume

clean:
	$(CARGO) clean
	rm -rf $(OUT)
