PY ?= python3.11
VENV := .venv
VPY := $(VENV)/bin/python

.PHONY: demo test bench bench-quick venv clean

$(VENV)/.installed: requirements.txt
	test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -r requirements.txt
	touch $@

venv: $(VENV)/.installed

demo: venv
	$(VPY) -m bench.demo

test: venv
	$(VPY) -m pytest -q

bench: venv
	$(VPY) -m bench.core_bench

bench-quick: venv
	$(VPY) -m bench.core_bench --quick

clean:
	rm -rf out dist .pytest_cache
