# Quick start: `make demo` (install + offline demo) and `make test` (install + whole suite).
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
OUT    ?= demo_out

.PHONY: demo test lint install install-dev clean assets

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

install: $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[tflite,tts]"

install-dev: $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[all]"
	$(BIN)/python -m pip install --quiet --no-deps "trackers>=2.6"

demo: install
	$(BIN)/clearway demo --out $(OUT)

lint: install-dev
	$(BIN)/ruff check .

test: install-dev assets
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache

# Ultralytics sample images (bus.jpg, zidane.jpg) used by the detection tests; taken from the
# ultralytics wheel on the package registry (AGPL-3.0 images, never committed).
ULTRALYTICS_WHEEL_VERSION ?= 8.4.190
assets: $(BIN)/python
	@mkdir -p .cache/assets
	@if [ ! -f .cache/assets/bus.jpg ]; then \
	  tmp=$$(mktemp -d); \
	  $(BIN)/python -m pip download --quiet --no-deps -d $$tmp ultralytics==$(ULTRALYTICS_WHEEL_VERSION) && \
	  $(BIN)/python -c "import zipfile,glob,sys; z=zipfile.ZipFile(glob.glob(sys.argv[1]+'/*.whl')[0]); [open('.cache/assets/'+n.split('/')[-1],'wb').write(z.read(n)) for n in ('ultralytics/assets/bus.jpg','ultralytics/assets/zidane.jpg')]" $$tmp; \
	  rm -rf $$tmp; fi
