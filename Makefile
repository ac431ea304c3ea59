# Two commands do all the set-up on a fresh machine (each makes its own virtual environment):
#   make demo   - install quatbatch (+ scipy for the side-by-side figures, pygltflib for .glb) and run the main job
#   make test   - install quatbatch with its test extras and run the whole test suite
PYTHON ?= python3
DEMO_VENV ?= .venv
TEST_VENV ?= .venv-test

.PHONY: demo test lint clean clean-cache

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

test: $(TEST_VENV)/.installed
	$(TEST_VENV)/bin/python -m pytest

lint: $(TEST_VENV)/.installed
	$(TEST_VENV)/bin/ruff check .

# Numba's cache checks only each kernel's own file: after editing a shared helper
# (quatbatch/kernels/scalar.py), drop the cached machine code.
clean-cache:
	find quatbatch -name '*.nbi' -delete -o -name '*.nbc' -delete

clean: clean-cache
	rm -rf $(DEMO_VENV) $(TEST_VENV) build *.egg-info
