# The two commands of the README's quick start.
#   make demo   installs everything, then runs `showme demo`
#   make test   installs everything (with the test tools), then runs the tests (all but the
#               end-to-end ones marked slow: under 10 minutes on 2 cores)
#   make test-slow  the end-to-end tests (pytest -m slow)
.PHONY: demo test test-slow setup bench

setup:
	bash scripts/setup.sh

demo: setup
	.venv/bin/showme demo --out demo_out

test:
	bash scripts/setup.sh test
	.venv/bin/python -m pytest -q -m "not slow"

test-slow:
	bash scripts/setup.sh test
	.venv/bin/python -m pytest -q -m slow

bench: setup
	.venv/bin/python benchmarks/bench_evaluate.py
