# The two commands of the README, plus the benchmarks (long; not part of the tests).
.PHONY: setup run test bench bench-cycles

setup:
	@bash .ci/setup.sh

# Main job on the embedded default: relit renders of the bundled T-shirt under every bundled environment.
run: setup
	@.venv/bin/fabricdiffusion render --out out/renders

test: setup
	@.venv/bin/python -m pytest -q

bench: setup
	@PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_viewport.py

bench-cycles: setup
	@test -x .venv-bpy/bin/python || (python3.11 -m venv .venv-bpy && .venv-bpy/bin/pip install -q "bpy==5.0.1" "numpy<2")
	@PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_cycles_reference.py
