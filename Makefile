# Two entry points for a fresh clone: `make demo` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test venv bench clean samples fuzz

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/baroins inspect sample_logs/copter_short.bin
	$(BIN)/baroins fuse sample_logs/copter_short.bin -o out/demo --report
	@echo "demo outputs in out/demo/ (fused.csv, covariance.csv, gains.csv, summary.json, *.png, report.html)"

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

# the fuzz run of docs/benchmarks.md: 1000 seeded byte mutants and 1000 seeded poisoned
# samples (one value of one column, docs/robustness.md) per format through inspect and fuse
# (hours of CPU on 2 cores: every fuse identifies its noise model); FUZZ_ARGS="-n 100 --seed 3"
# for a shorter or other run, "--mode poison" (or bytes) for one kind only
fuzz: $(STAMP)
	$(BIN)/python benchmarks/fuzz.py $(FUZZ_ARGS)

samples: $(STAMP)
	$(BIN)/python -m baroins_cli.sim.samples

clean:
	rm -rf $(VENV) out .pytest_cache
