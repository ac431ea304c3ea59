# Two commands do all the set-up on a fresh machine (each makes its own virtual environment):
#   make demo   - install quatbatch (+ scipy for the side-by-side figures, pygltflib for .glb) and run the main job
#   make test   - install quatbatch with its test extras and run the whole test suite
PYTHON ?= python3
DEMO_VENV ?= .venv
TEST_VENV ?= .venv-test

NODE_DIR ?= .node
GLTF_VALIDATOR ?= gltf-validator@2.0.0-dev.3.10
# The peers of the meshopt tests: gltfpack and glTF-Transform write meshopt files for the
# reader to decode, three.js (GLTFLoader + MeshoptDecoder) reads the files quatbatch writes.
MESHOPT_PEERS ?= gltfpack@1.3.0 @gltf-transform/cli@4.5.1 three@0.188.0

.PHONY: demo test lint clean clean-cache node-tools

$(DEMO_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(DEMO_VENV)
	$(DEMO_VENV)/bin/python -m pip install -q --upgrade pip
	$(DEMO_VENV)/bin/python -m pip install -q ".[scipy,gltf]"
	touch $@

$(TEST_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(TEST_VENV)
	$(TEST_VENV)/bin/python -m pip install -q --upgrade pip
	$(TEST_VENV)/bin/python -m pip install -q -e ".[test]" ruff
	touch $@

demo: $(DEMO_VENV)/.installed
	$(DEMO_VENV)/bin/quatbatch demo

# The Khronos glTF-Validator (npm) for the tests that validate what quatbatch writes, and
# the meshopt peers; without Node/npm those tests skip with the reason.
$(NODE_DIR)/.installed: Makefile
	@if command -v npm >/dev/null 2>&1; then \
		npm install --silent --no-audit --no-fund --prefix $(NODE_DIR) $(GLTF_VALIDATOR) $(MESHOPT_PEERS) \
		&& touch $@ \
		|| echo "npm install failed: the glTF-Validator and meshopt peer tests will skip"; \
	else echo "npm not found: the glTF-Validator and meshopt peer tests will skip"; fi

node-tools: $(NODE_DIR)/.installed

test: $(TEST_VENV)/.installed node-tools
	$(TEST_VENV)/bin/python -m pytest

lint: $(TEST_VENV)/.installed
	$(TEST_VENV)/bin/ruff check .

# Numba's cache checks only each kernel's own file: after editing a shared helper
# (quatbatch/kernels/scalar.py), drop the cached machine code.
clean-cache:
	find quatbatch -name '*.nbi' -delete -o -name '*.nbc' -delete

clean: clean-cache
	rm -rf $(DEMO_VENV) $(TEST_VENV) $(NODE_DIR) build *.egg-info
