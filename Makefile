# One entry point for a fresh clone: `make test` creates .venv if it is missing, installs, runs the suite.
# `make install` installs everything (the dev extra: train, export, viz and the test tools). On a machine without a
# GPU, `make install TORCH_INDEX=https://download.pytorch.org/whl/cpu` takes torch's CPU build first (without the
# CUDA build's several GB of nvidia wheels).
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
TORCH_INDEX ?=

.PHONY: install test demo clean

$(BIN)/epfv2: pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(if $(TORCH_INDEX),$(BIN)/pip install -q torch --index-url $(TORCH_INDEX))
	$(BIN)/pip install -q -e '.[dev]'
	touch $(BIN)/epfv2

install: $(BIN)/epfv2

# Offline, CPU-only, deterministic; one pytest-xdist worker per core, each with one torch thread (the tests' tensors
# are small, so processes use the cores better than intra-op threads). Exit code 5 (no tests collected) is not a
# failure of the suite.
test: install
	HF_HUB_OFFLINE=1 CUDA_VISIBLE_DEVICES= OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -n auto tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "no tests ran"; exit 0; fi; exit $$rc

demo: install
	$(BIN)/epfv2 demo

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
