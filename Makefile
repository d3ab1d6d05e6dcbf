PY ?= python3.11
VENV := .venv
VPY := $(VENV)/bin/python
LTS := .venv42
LTS45 := .venv45
# the extension's own tests, run on each LTS Blender as well
LTS_TESTS := tests/test_addon.py tests/test_addon_lifecycle.py tests/test_addon_probes.py tests/test_addon_relight.py tests/test_lightmap_export.py tests/test_package.py

.PHONY: demo test test-fast lint bench bench-quick bench-issues build venv samples clean web

$(VENV)/.installed: requirements.txt
	test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -r requirements.txt
	printf '#!/bin/sh\n# radiosity CLI without a Blender binary: the extension inside the bpy module\nexec "%s" "%s" "$$@"\n' \
		"$(CURDIR)/$(VPY)" "$(CURDIR)/addon/standalone.py" > $(VENV)/bin/radiosity
	chmod +x $(VENV)/bin/radiosity
	touch $@

venv: $(VENV)/.installed

demo: venv
	$(VPY) -m bench.demo
	mkdir -p out
	$(VENV)/bin/radiosity bake sample_blends/cornell_box.blend -o out/cornell_box_baked.blend
	$(VENV)/bin/radiosity render sample_blends/cornell_spheres.blend -o out/cornell_spheres.png --resolution 640x480

$(LTS)/.installed: requirements-lts.txt
	test -x $(LTS)/bin/python || $(PY) -m venv $(LTS)
	$(LTS)/bin/python -m pip install --quiet -r requirements-lts.txt
	touch $@

$(LTS45)/.installed: requirements-lts45.txt
	test -x $(LTS45)/bin/python || $(PY) -m venv $(LTS45)
	$(LTS45)/bin/python -m pip install --quiet -r requirements-lts45.txt
	touch $@

# three.js for the web-client test (npm is a Debian package; .ci/run installs it and chromium)
WEB := tests/web/node_modules/.installed
$(WEB): tests/web/package.json tests/web/package-lock.json
	npm ci --prefix tests/web --no-audit --no-fund --loglevel=error
	touch $@

web: $(WEB)

# the whole suite on Blender 5.0, then the extension, lightmap and package tests on 4.2 LTS
# and 4.5 LTS
test: venv build $(LTS)/.installed $(LTS45)/.installed $(WEB)
	$(call pytest_run,$(VPY),-q --durations=15)
	$(call pytest_run,$(LTS)/bin/python,-q -p no:cacheprovider $(LTS_TESTS))
	$(call pytest_run,$(LTS45)/bin/python,-q -p no:cacheprovider $(LTS_TESTS))

# a run that crashes (a signal in native code) names no test: conftest.py writes each test's
# name to $(LAST_TEST) as it starts, and a failed run prints the last one
LAST_TEST := out/.last-test
define pytest_run
mkdir -p out && RADIOSITY_LAST_TEST=$(LAST_TEST) $(1) -m pytest $(2) || \
	{ rc=$$?; echo "pytest ended with status $$rc; the last test it started: $$(cat $(LAST_TEST) 2>/dev/null)"; exit $$rc; }
endef

# the edit-test loop: everything but the slow, Cycles and browser tests, on Blender 5.0
test-fast: venv build
	$(VPY) -m pytest -q -m "not slow and not cycles and not browser"

# ruff, configured in pyproject.toml
lint: venv
	$(VENV)/bin/ruff check .

# the report (bench/report.md, bench/report/*.png, bench/results/latest.json): ours against
# Cycles in one run; matplotlib for its plots comes from requirements-bench.txt
$(VENV)/.bench: $(VENV)/.installed requirements-bench.txt
	$(VPY) -m pip install --quiet -r requirements-bench.txt
	touch $@

bench: $(VENV)/.bench
	$(VPY) -m bench.report

bench-quick: $(VENV)/.bench
	$(VPY) -m bench.report --quick

# the stage benchmarks (core, extension, lightmap, preview) behind the README's figures
bench-issues: venv
	$(VPY) -m bench.core_bench
	$(VPY) -m bench.addon_bench
	$(VPY) -m bench.lightmap_bench
	$(VPY) -m bench.preview_bench

build: venv
	$(VPY) bench/build_extension.py

samples: venv
	$(VPY) sample_blends/make_samples.py

clean:
	rm -rf out dist wheels .pytest_cache
