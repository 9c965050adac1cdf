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

# The quick suite runs on two pytest-xdist workers (more on a machine with more cores, at most 4), each
# with one BLAS/OpenMP/torch thread: most tests are single-threaded (COLMAP, the renderer, numpy), so two
# workers use both cores; two threads per worker on 2 cores made torch's tests 2-5x slower.
TEST_THREADS = OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
test:
	bash scripts/setup.sh test
	$(TEST_THREADS) .venv/bin/python -m pytest -q -m "not slow" -n auto --maxprocesses 4 --dist worksteal

test-slow:
	bash scripts/setup.sh test
	.venv/bin/python -m pytest -q -m slow

bench: setup
	.venv/bin/python benchmarks/bench_evaluate.py
