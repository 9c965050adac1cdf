# The two commands of the README's quick start.
#   make demo   installs everything, then runs `showme demo`
#   make test   installs everything (with the test tools), then runs the tests
.PHONY: demo test setup bench

setup:
	bash scripts/setup.sh

demo: setup
	.venv/bin/showme demo --out demo_out

test:
	bash scripts/setup.sh test
	.venv/bin/python -m pytest -q

bench: setup
	.venv/bin/python benchmarks/bench_evaluate.py
