# kbrec: two commands on a fresh machine.
#   make demo   set everything up (virtual environment, packages, Debian's libusb for open3d) and run the main job
#   make test   set everything up and run the whole test suite
# Other targets: make setup, make test-fast (the tests without the slow marker, about a minute), make bench,
# make experiments (the published experiments on synthetic data), make clean.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.kbrec-installed

.PHONY: setup demo test test-fast bench experiments clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup-system.sh
	bash scripts/setup-system.sh
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

demo: $(STAMP)
	$(BIN)/kbrec demo

# Two workers (pytest-xdist), each taking a whole test file at a time so that a module's fixtures are built once:
# the suite in about 7 minutes on 2 cores instead of 11.
test: $(STAMP)
	mkdir -p .reports
	$(BIN)/python -m pytest -n 2 --dist loadfile --junitxml=.reports/junit.xml

test-fast: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadfile -m "not slow" -q

bench: $(STAMP)
	cd benchmarks && for b in bench_domain_load bench_synth bench_features bench_crf bench_eval bench_refine bench_dense bench_perception bench_frames bench_replay bench_anchoring bench_writeback; do ../$(BIN)/python $$b.py || exit 1; done

experiments: $(STAMP)
	$(BIN)/python experiments/run_all.py

clean:
	rm -rf $(VENV) .reports .pytest_cache
