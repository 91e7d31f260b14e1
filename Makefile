# bakecli developer targets. Every target creates or updates .venv itself.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Blender (PyPI bpy) lives in a venv of its own: it needs numpy < 2 (see tests_blender/)
BLENDER_VENV := .venv-blender
BLENDER_STAMP := $(BLENDER_VENV)/.installed

.PHONY: demo test test-blender bench bench-blender bench-ao bench-load skew lint venv clean

venv: $(STAMP)

# setup.py compiles bakecli/_c/ (MikkTSpace) at install: its sources are inputs too
$(STAMP): pyproject.toml setup.py $(wildcard bakecli/_c/*.c bakecli/_c/*.h bakecli/_c/build.py)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# Bake every *_low / *_high pair in sample_assets/ into out/.
demo: $(STAMP)
	$(BIN)/python sample_assets/bake_all.py --out out

test: $(STAMP)
	$(BIN)/python -m pytest -q

# Blender as the consumer: renders our maps beside Blender's own bake (tests_blender/).
# Fails, never skips, when bpy cannot be installed or imported.
$(BLENDER_STAMP): tests_blender/requirements.txt
	test -x $(BLENDER_VENV)/bin/python || $(PYTHON) -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(BLENDER_VENV)/bin/python -m pip install --quiet -r tests_blender/requirements.txt
	$(BLENDER_VENV)/bin/python -c "import bpy; print('bpy', bpy.app.version_string)"
	touch $(BLENDER_STAMP)

test-blender: $(STAMP) $(BLENDER_STAMP)
	BAKECLI_BPY_PYTHON=$(BLENDER_VENV)/bin/python $(BIN)/python -m pytest -q tests_blender
	@cat out/test-blender/psnr.md out/test-blender/texture_psnr.md

# The --ray-normals choices measured on hard-edged pairs (docs/conventions/rays-and-hits.md:
# Ray directions at hard edges); rewrites docs/skew.png.
skew: $(STAMP) $(BLENDER_STAMP)
	$(BIN)/python bench/skew.py

bench: $(STAMP)
	$(BIN)/python bench/bench.py
	$(BIN)/python bench/hit_maps_cost.py

# The Blender column (issue 17): bakecli's CLI against Blender Cycles (bpy) on the bench
# pair at 2048, whole processes, alternating (bench/blender_bench.py). Not in `make bench`:
# it needs the bpy venv and minutes more.
bench-blender: $(STAMP) $(BLENDER_STAMP)
	$(BIN)/python bench/bench.py --blender

# Ambient occlusion against Blender (issue 23): Cycles' AO bake (64 samples, AO distance 0.5)
# beside bakecli's `--maps ao --ao-distance 0.5` on the bench pair at 1024, whole processes,
# alternating, and both maps' error on a floor beside a wall against the closed form
# (bench/ao_bench.py). AO_ARGS: e.g. --bakecli-root TREE (another checkout's bakecli), --runs N.
AO_ARGS ?=
bench-ao: $(STAMP) $(BLENDER_STAMP)
	$(BIN)/python bench/ao_bench.py $(AO_ARGS)

# The load table (issue 25): the bench high-poly as OBJ, PLY, FBX, USDC and glb, loaded by
# bakecli and by Blender's importers, fresh processes alternating (bench/load_bench.py).
bench-load: $(STAMP) $(BLENDER_STAMP)
	$(BIN)/python bench/load_bench.py --bpy $(BLENDER_VENV)/bin/python

lint: $(STAMP)
	$(BIN)/ruff check bakecli tests tests_blender bench sample_assets

clean:
	rm -rf out .pytest_cache
