# Two commands do everything on a fresh machine:
#   make demo   set up, then render the demo night street under the HD pattern and the high beams
#   make test   set up, then run the test suite
#   (make reproduce: the paper's experiments on ledsim data, about 2 hours on 2 cores)
VENV      ?= .venv
PY        := $(VENV)/bin/python
PYTHON    ?= python3
DEMO_OUT  ?= out/demo
DEMO_ARGS ?= --illumination checker0.5 --illumination hb --width 1280 --height 720 --spp 4 --ego-spp 64 --denoise scene-lights

.PHONY: setup demo test test-slow bench reproduce clean

setup: $(VENV)/.installed

# Two steps, so that `make demo` installs only what the render needs (the package + the denoiser the
# demo uses), with uv (docs/getting_started.md says how much faster); `make test` (and everything
# else) adds torch, ray and the test tools on top.
# libLLVM > 15 is needed by drjit's CPU backend; Debian's libllvm19 is the tested one.
$(VENV)/.demo-installed: pyproject.toml
	@bash tools/ensure_llvm.sh
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q 'uv>=0.13'
	$(VENV)/bin/uv pip install -q --python $(PY) -e '.[denoise]'
	@touch $@

# pip, not uv, for torch: pip's configuration knows where the pinned CPU wheel lies.
$(VENV)/.installed: $(VENV)/.demo-installed
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[depth,test,ray,denoise]'
	@touch $@

demo: $(VENV)/.demo-installed
	$(VENV)/bin/ledsim render scenes/demo_street.xml $(DEMO_ARGS) --out $(DEMO_OUT) --overwrite

test: setup
	$(PY) -m pytest -q

test-slow: setup
	$(PY) -m pytest -q -m slow

# The paper's experiments on ledsim data (dataset, 3 seeds, cross-domain, data efficiency): ~2 h on 2 cores.
reproduce: setup
	$(VENV)/bin/led-depth reproduce configs/reproduce_cpu.toml --out out/reproduce-cpu

bench: setup
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) out
