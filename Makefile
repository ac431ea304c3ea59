# Two commands do all the set-up on a fresh machine (each makes its own virtual environment):
#   make demo   - install quatbatch (+ scipy for the side-by-side figures, pygltflib for .glb) and run the main job
#   make test   - install quatbatch with its test extras and run the whole test suite
# and, for CI and maintainers (each in its own virtual environment too):
#   make test-core    - the core tests only (TEST_VENV)
#   make test-lowest  - the core tests (and the extras') on the lowest versions pyproject.toml
#                       allows (LOWEST_VENV)
#   make docs         - the documentation site into docs/_build/html (DOCS_VENV)
#   make typecheck    - mypy --strict on quatbatch/ and tests/typing/usage.py (TEST_VENV)
# Another Python: make test PYTHON=python3.13 TEST_VENV=.venv-test-3.13 (one venv per version).
PYTHON ?= python3
DEMO_VENV ?= .venv
TEST_VENV ?= .venv-test
LOWEST_VENV ?= .venv-lowest
DOCS_VENV ?= .venv-docs
# DOCS_QUICK=1: the gallery's pages without running its examples (a quicker local build).
DOCS_QUICK ?= 0

# The core tests: every public function's math against scipy, mpmath and closed forms, their
# doctests, BVH files (no extra needed), the layout; nothing of glTF writing, the command line,
# Dask, compression or the examples. What the [test-core] extra is for.
CORE_TESTS ?= tests/test_algebra.py tests/test_convert.py tests/test_euler.py \
	tests/test_interp.py tests/test_kinematics.py tests/test_tracks.py tests/test_components.py \
	tests/test_skeleton.py tests/test_accuracy.py tests/test_accuracy_float32.py \
	tests/test_branch_points.py tests/test_vmath.py tests/test_libm_pass.py \
	tests/test_bad_input.py tests/test_properties.py tests/test_small_calls.py \
	tests/test_row_blocks.py tests/test_import.py tests/test_layout.py tests/test_bvh.py \
	quatbatch/algebra.py quatbatch/convert.py quatbatch/euler.py quatbatch/interp.py \
	quatbatch/kinematics.py quatbatch/reduction.py quatbatch/sequences.py quatbatch/tracks.py \
	quatbatch/skeleton.py quatbatch/io/bvh

NODE_DIR ?= .node
GLTF_VALIDATOR ?= gltf-validator@2.0.0-dev.3.10
# The peers of the meshopt tests: gltfpack and glTF-Transform write meshopt files for the
# reader to decode, three.js (GLTFLoader + MeshoptDecoder) reads the files quatbatch writes.
MESHOPT_PEERS ?= gltfpack@1.3.0 @gltf-transform/cli@4.5.1 three@0.188.0

.PHONY: demo test test-core test-lowest docs lint typecheck clean clean-cache node-tools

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

# The lowest versions that pyproject.toml allows of every direct dependency (numpy, numba, the
# [test-core] extra and the [gltf], [dask], [zarr] and [plot] extras), by uv's lowest-direct
# resolution (pip has none); what they depend on in turn is the newest that fits. Run it with
# the oldest supported Python. An editable install ships no compiled kernels, so the tests
# compile them for these versions. ([scipy]'s floor, 1.14, is below [test-core]'s 1.17.1:
# the tests' reference.)
LOWEST_EXTRAS ?= test-core,gltf,dask,zarr,plot
LOWEST_TESTS ?= $(CORE_TESTS) tests/test_gltf.py tests/test_dask.py tests/test_examples.py
$(LOWEST_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv --clear $(LOWEST_VENV)
	$(LOWEST_VENV)/bin/python -m pip install -q --upgrade pip uv
	$(LOWEST_VENV)/bin/uv pip install -q --python $(LOWEST_VENV)/bin/python \
		--resolution lowest-direct -e ".[$(LOWEST_EXTRAS)]"
	touch $@

$(DOCS_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(DOCS_VENV)
	$(DOCS_VENV)/bin/python -m pip install -q --upgrade pip
	$(DOCS_VENV)/bin/python -m pip install -q -e ".[docs]"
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

test-core: $(TEST_VENV)/.installed
	$(TEST_VENV)/bin/python -m pytest $(CORE_TESTS)

test-lowest: $(LOWEST_VENV)/.installed
	@$(LOWEST_VENV)/bin/python -c "import sys; from importlib.metadata import version as v; \
		print('lowest versions: python', sys.version.split()[0], *(f'{n} {v(n)}' for n in \
		('numpy', 'numba', 'scipy', 'numpy-quaternion', 'pygltflib', 'dask', 'zarr', \
		'matplotlib', 'pytest', 'hypothesis', 'mpmath')))"
	$(LOWEST_VENV)/bin/python -m pytest $(LOWEST_TESTS)

# The site, with warnings as errors, the gallery's examples run (unless DOCS_QUICK=1), then the
# doctests of its pages (conventions, migration tables, the files guide) by pytest, with the
# project's doctest options. The API pages' examples are the docstrings' doctests: `make test`.
docs: $(DOCS_VENV)/.installed
	$(DOCS_VENV)/bin/sphinx-build -W --keep-going -q -b html \
		$(if $(filter 1,$(DOCS_QUICK)),-D plot_gallery=0) docs docs/_build/html
	$(DOCS_VENV)/bin/python -m pytest -q -p no:cacheprovider --doctest-glob="*.rst" \
		docs/conventions.rst docs/files.rst docs/migration
	@echo "docs: open docs/_build/html/index.html"

lint: $(TEST_VENV)/.installed
	$(TEST_VENV)/bin/ruff check .

# pyproject.toml's [tool.mypy] (strict; the Numba kernels' override and why), on the package
# and on the typed usage file whose assert_type calls pin the public signatures' results.
typecheck: $(TEST_VENV)/.installed
	$(TEST_VENV)/bin/python -m mypy quatbatch tests/typing/usage.py

# Numba's cache checks only each kernel's own file: after editing a shared helper
# (quatbatch/kernels/scalar.py), drop the cached machine code.
clean-cache:
	find quatbatch -name '*.nbi' -delete -o -name '*.nbc' -delete

clean: clean-cache
	rm -rf $(DEMO_VENV) $(TEST_VENV) $(LOWEST_VENV) $(DOCS_VENV) $(NODE_DIR) build *.egg-info \
		docs/_build
