# Quick start: `make demo` (install + offline demo) and `make test` (install + whole suite).
# Both install the exact versions (and hashes) pinned in uv.lock; `make test-latest` tries the newest ones.
PYTHON     ?= python3
UV_VERSION ?= 0.13.15
TOOLS      ?= .tools
UV          = $(TOOLS)/bin/uv
VENV        = .venv
BIN         = $(VENV)/bin
OUT        ?= demo_out
export UV_PROJECT_ENVIRONMENT = $(VENV)

.PHONY: demo test test-latest lint install install-dev lock wheel-smoke pip-track-smoke clean assets

# uv itself, pinned, in a small bootstrap venv (the only thing installed from an unlocked resolve).
$(UV):
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/python -m pip install --quiet "uv==$(UV_VERSION)"

install: $(UV)
	$(UV) sync --locked --quiet --extra tflite --extra tts

install-dev: $(UV)
	$(UV) sync --locked --quiet --extra all

demo: install
	$(BIN)/clearway demo --out $(OUT)

lint: install-dev
	$(BIN)/ruff check .

test: install-dev assets
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

# Refresh uv.lock to the newest versions pyproject.toml allows (commit the result once `make test` passes).
lock: $(UV)
	$(UV) lock --upgrade

# The suite against the newest versions pyproject.toml allows, in its own venv: finds drift on purpose.
test-latest: $(UV) assets
	rm -rf .venv-latest
	$(UV) venv --quiet .venv-latest
	VIRTUAL_ENV=.venv-latest $(UV) pip install --quiet --upgrade --resolution highest -e ".[all]"
	VIRTUAL_ENV=.venv-latest $(UV) pip list --format freeze > .venv-latest/versions.txt
	.venv-latest/bin/ruff check .
	CLEARWAY_UNLOCKED=1 .venv-latest/bin/python -m pytest

# Build the wheel, install it with the locked run-time dependencies into a fresh venv (no source tree on
# the path) and run it: proves that presets, schema, labels and the C header ship as package data.
wheel-smoke: $(UV)
	rm -rf dist .venv-wheel
	$(UV) build --quiet --wheel --out-dir dist
	$(UV) export --quiet --frozen --no-emit-project --no-dev --extra tflite --extra tts -o dist/requirements.txt
	$(UV) venv --quiet .venv-wheel
	VIRTUAL_ENV=.venv-wheel $(UV) pip install --quiet --require-hashes -r dist/requirements.txt
	VIRTUAL_ENV=.venv-wheel $(UV) pip install --quiet --no-deps dist/clearway-*.whl
	cd dist && ../.venv-wheel/bin/clearway --help >/dev/null
	cd dist && ../.venv-wheel/bin/clearway info
	cd dist && ../.venv-wheel/bin/python -c "import clearway, sys; assert 'site-packages' in clearway.__file__, clearway.__file__"
	cd dist && ../.venv-wheel/bin/clearway demo --max-frames 4 --out wheel_demo
	test -s dist/wheel_demo/demo.jsonl

# What a user gets from plain pip (no lock, no manual steps): `pip install "clearway[track]"` must give one
# OpenCV (the headless contrib build) and a working ByteTrack.
pip-track-smoke:
	rm -rf .venv-pip
	$(PYTHON) -m venv .venv-pip
	.venv-pip/bin/python -m pip install --quiet ".[track]"
	.venv-pip/bin/python -m pip check
	cd /tmp && $(CURDIR)/.venv-pip/bin/python $(CURDIR)/.ci/track_smoke.py

clean:
	rm -rf $(VENV) $(TOOLS) .venv-latest .venv-wheel .venv-pip dist $(OUT) .pytest_cache

# Ultralytics sample images (bus.jpg, zidane.jpg) used by the detection tests; taken from the
# ultralytics wheel on the package registry (AGPL-3.0 images, never committed).
ULTRALYTICS_WHEEL_VERSION ?= 8.4.190
assets: $(UV)
	@mkdir -p .cache/assets
	@if [ ! -f .cache/assets/bus.jpg ]; then \
	  tmp=$$(mktemp -d); \
	  $(TOOLS)/bin/python -m pip download --quiet --no-deps -d $$tmp ultralytics==$(ULTRALYTICS_WHEEL_VERSION) && \
	  $(TOOLS)/bin/python -c "import zipfile,glob,sys; z=zipfile.ZipFile(glob.glob(sys.argv[1]+'/*.whl')[0]); [open('.cache/assets/'+n.split('/')[-1],'wb').write(z.read(n)) for n in ('ultralytics/assets/bus.jpg','ultralytics/assets/zidane.jpg')]" $$tmp; \
	  rm -rf $$tmp; fi

# ---- training stack (docs/training.md) ------------------------------------------------------------------
# torch is the CPU build from the machine's wheel folder (/opt/wheels, uv does not look there unless told;
# PyPI has only multi-GB CUDA builds for Linux x86-64), with torchvision and ultralytics, pinned with hashes
# in requirements/train.txt and installed into its own venv, so the locked .venv stays light.
TRAIN_VENV  ?= .venv-train
TFLITE_VENV ?= .venv-tflite
WHEELS      ?= /opt/wheels
TRAIN_PY    ?= python3.11
.PHONY: train-env train-lock tflite-env tflite-lock test-train

train-env: $(UV)
	@if [ ! -f $(TRAIN_VENV)/.stamp ] || [ requirements/train.txt -nt $(TRAIN_VENV)/.stamp ]; then \
	  rm -rf $(TRAIN_VENV) && $(UV) venv --quiet --python $(TRAIN_PY) $(TRAIN_VENV) && \
	  VIRTUAL_ENV=$(TRAIN_VENV) $(UV) pip install --quiet --require-hashes --find-links $(WHEELS) -r requirements/train.txt && \
	  VIRTUAL_ENV=$(TRAIN_VENV) $(UV) pip install --quiet --no-deps -e . && touch $(TRAIN_VENV)/.stamp; \
	else VIRTUAL_ENV=$(TRAIN_VENV) $(UV) pip install --quiet --no-deps -e .; fi

# Re-pin requirements/train.txt from requirements/train.in, held to the versions uv.lock already uses.
train-lock: $(UV)
	$(UV) export --quiet --frozen --no-emit-project --no-dev --no-hashes --extra dev --extra eval --extra tflite -o requirements/.core.txt
	$(UV) pip compile --quiet requirements/train.in --python-version 3.11 --python-platform x86_64-manylinux_2_28 \
	  --find-links $(WHEELS) --generate-hashes --override requirements/train-overrides.txt -c requirements/.core.txt \
	  --no-header --emit-find-links -o requirements/train.txt
	rm -f requirements/.core.txt

# TFLite int8 converter (onnx2tf + TensorFlow CPU, ~2.4 GB): optional, not part of CI.
tflite-env: $(UV)
	@if [ ! -f $(TFLITE_VENV)/.stamp ] || [ requirements/tflite.txt -nt $(TFLITE_VENV)/.stamp ]; then \
	  rm -rf $(TFLITE_VENV) && $(UV) venv --quiet --python $(TRAIN_PY) $(TFLITE_VENV) && \
	  VIRTUAL_ENV=$(TFLITE_VENV) $(UV) pip install --quiet --require-hashes -r requirements/tflite.txt && \
	  VIRTUAL_ENV=$(TFLITE_VENV) $(UV) pip install --quiet --require-hashes --no-deps -r requirements/tflite-nodeps.txt && \
	  touch $(TFLITE_VENV)/.stamp; fi

tflite-lock: $(UV)
	$(UV) pip compile --quiet requirements/tflite.in --python-version 3.11 --python-platform x86_64-manylinux_2_28 \
	  --generate-hashes --no-header -o requirements/tflite.txt
	$(UV) pip compile --quiet requirements/tflite-nodeps.in --no-deps --python-version 3.11 \
	  --python-platform x86_64-manylinux_2_28 --generate-hashes --no-header -o requirements/tflite-nodeps.txt

# The training tests alone (the chain smoke test runs the training venv's clearway).
test-train: install-dev train-env
	$(BIN)/python -m pytest tests/datasets/test_datasets.py tests/e2e/test_training_chain.py
