# hopbot: `make demo` plans the paper's hop, `make test` runs every test.
# Both set up .venv/ first, so they work on a fresh machine with Python 3.11.
PY      := .venv/bin/python
HOPBOT  := .venv/bin/hopbot
STAMP   := .venv/.installed

.PHONY: demo test test-all docs docs-all docs-hoprest seeds lock venv clean firmware-deps firmware default-table bench bench-link fuzz

LOCK    := host/requirements.lock

# The lock pins every package to the versions the suite passed with; the
# project itself goes in editable, without resolving its ranges again.
$(STAMP): host/pyproject.toml $(LOCK)
	python3 -m venv .venv
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps -e host
	touch $(STAMP)

venv: $(STAMP)

# The default robot's hop-to-rest plan (exit 3: the S777 needs more than 0.85 of
# its line, the summary says where), the plan of a servo that hops (2 x S777 at
# 330 Hz, replayed in MuJoCo), the paper's steady cycle (exit 1: limits broken).
demo: $(STAMP)
	mkdir -p out
	$(HOPBOT) plan -o out/plan.json; status=$$?; \
	  if [ $$status -ne 0 ] && [ $$status -ne 3 ]; then exit $$status; fi
	$(HOPBOT) plan --servo-scale 2 --frame-rate 330 --replay 5 -o out/plan-x2-330.json
	$(HOPBOT) plan --method paper -o out/plan-paper.json; status=$$?; \
	  if [ $$status -gt 1 ]; then exit $$status; fi
	$(HOPBOT) report out/plan.json -o out/figures
	$(HOPBOT) report out/plan-x2-330.json -o out/figures-x2-330
	$(HOPBOT) report out/plan-paper.json -o out/figures-paper

# `make test` stays within minutes on 2 cores; long searches are marked slow.
# The tests run on WORKERS processes (pytest-xdist); each builds its own
# session fixtures (the firmware, the optimizer's first stage) once.
WORKERS ?= 2
test: $(STAMP) firmware-deps
	$(PY) -m pytest -q -n $(WORKERS) -m "not slow" tests

test-all: $(STAMP) firmware-deps
	$(PY) -m pytest -q -n $(WORKERS) tests

# The firmware tests need the AVR toolchain and libsimavr; a fresh CI
# machine (root, Debian/Ubuntu) gets them here. A host C compiler builds
# the simavr harness; clang with libFuzzer (Debian 12: clang-14 needs
# libclang-rt-14-dev for libclang_rt.fuzzer) builds the link fuzzer.
FUZZ_PROBE := echo 'int LLVMFuzzerTestOneInput(const char *d, unsigned long n) \
	{ (void)d; (void)n; return 0; }' | clang -x c -fsanitize=fuzzer - \
	-o /dev/null 2>/dev/null
firmware-deps:
	@if command -v avr-gcc >/dev/null && command -v avr-objcopy >/dev/null \
	    && command -v simavr >/dev/null && command -v cc >/dev/null \
	    && command -v clang >/dev/null && $(FUZZ_PROBE) \
	    && [ -f /usr/lib/avr/include/util/crc16.h ] \
	    && [ -f /usr/include/simavr/sim_avr.h ]; then :; else \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  $$SUDO apt-get update && $$SUDO apt-get install -y gcc-avr avr-libc \
	    binutils-avr simavr libsimavr-dev gcc libc6-dev clang \
	    && { $(FUZZ_PROBE) || $$SUDO apt-get install -y \
	      "libclang-rt-$$(clang -dumpversion | cut -d. -f1)-dev"; }; fi

firmware: firmware-deps
	$(MAKE) -C firmware

# Regenerate the firmware's built-in table from the default plan (its best
# attempt on the S777: exit 3 is expected, docs/hop-to-rest.md).
default-table: $(STAMP)
	mkdir -p out
	$(HOPBOT) plan -o out/plan.json; status=$$?; \
	  if [ $$status -ne 0 ] && [ $$status -ne 3 ]; then exit $$status; fi
	$(HOPBOT) pack out/plan.json -o out/plan.hbt --c-header firmware/default_table.h

# The stored solutions `hopbot plan` starts from (host/hopbot/data/seeds/): every
# stage from scratch, for the default robot and for 2 x S777 at 330 Hz (minutes
# and tens of minutes), then that servo's most-margin plan from its seed (about
# 5 min), and the damped servo's landing plan from the landing plan's solution
# (about 15 min; from the undamped seeds it takes far longer). After a change of
# the model: tests/test_planner.py says so.
# A cold solve may end in a worse local optimum than the committed seed: compare
# the peak drives before committing (docs/hop-to-rest.md, "Stored seeds").
LANDING_FLAGS := --capture-margin 0.01 --clearance 0.008 --normal-force 0.6
seeds: $(STAMP)
	$(HOPBOT) plan --cold --solution-out host/hopbot/data/seeds/s777-50hz.json; \
	  status=$$?; if [ $$status -ne 0 ] && [ $$status -ne 3 ]; then exit $$status; fi
	$(HOPBOT) plan --cold --servo-scale 2 --frame-rate 330 \
	  --solution-out host/hopbot/data/seeds/x2-330hz.json
	$(HOPBOT) plan --servo-scale 2 --frame-rate 330 --objective margin \
	  --solution-out host/hopbot/data/seeds/x2-330hz-margin.json
	mkdir -p out
	$(HOPBOT) plan --servo-scale 2 --frame-rate 330 $(LANDING_FLAGS) \
	  --solution-out out/landing-sol.json
	$(HOPBOT) plan --servo-scale 2 --frame-rate 330 $(LANDING_FLAGS) \
	  --derivative-gain 0.5 --warm-start out/landing-sol.json \
	  --solution-out host/hopbot/data/seeds/x2-330hz-damped.json

bench: $(STAMP) firmware-deps
	$(PY) -m hopbot.bench
	$(PY) tests/bench_firmware.py
	$(PY) tests/bench_link.py

bench-link: $(STAMP) firmware-deps
	$(PY) tests/bench_link.py

# libFuzzer on the link/store/validator for FUZZ_SECONDS (default 600);
# `make test` runs it for 20 s (tests/test_fuzz.py).
fuzz: firmware-deps
	$(MAKE) -C firmware fuzz FUZZ_SECONDS=$(or $(FUZZ_SECONDS),600)

# The figures in docs/ from the default plan, and every number of README.md
# and docs/*.md that the code computes in seconds (host/hopbot/docsgen.py);
# tests/test_docs_current.py (make test) fails when either is stale.
docs: $(STAMP)
	mkdir -p out
	$(HOPBOT) plan -o out/plan.json; status=$$?; \
	  if [ $$status -ne 0 ] && [ $$status -ne 3 ]; then exit $$status; fi
	$(HOPBOT) report out/plan.json -o docs/figures
	$(PY) -m hopbot.docsgen --write

# Also the numbers of the runs that take minutes each (MuJoCo replays, the
# closed loop); make test-all checks them.
docs-all: docs
	$(PY) -m hopbot.docsgen --write --slow

# The hop-to-rest study table of docs/hop-to-rest.md (IPOPT, several minutes).
docs-hoprest: $(STAMP)
	$(PY) -c "from hopbot.model import load_robot; \
	from hopbot.planner.hoprest_study import write_study; \
	write_study('docs/hop-to-rest.md', load_robot())"

# After a green `make test` on newer versions: write them into the lock.
lock: $(STAMP)
	{ sed -n '1,3p' $(LOCK); $(PY) -m pip freeze --exclude-editable; } > $(LOCK).new
	mv $(LOCK).new $(LOCK)

clean:
	rm -rf out .venv
