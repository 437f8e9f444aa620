# The two commands of the README, plus the benchmarks (long; not part of the tests).
.PHONY: setup run test test-fast fuzz bench bench-app bench-memory bench-cycles

setup:
	@bash .ci/setup.sh

# Main job on the embedded default: the desktop app on the bundled sample photo, garment and capture.
# With no display: the same app under Xvfb for a screenshot, and relit renders of the T-shirt, headless.
run: setup
	@if [ -n "$$DISPLAY$$WAYLAND_DISPLAY" ]; then \
		.venv/bin/fabricdiffusion app; \
	else \
		echo "no display: running the app under Xvfb for a screenshot, then the headless renders"; \
		xvfb-run -a -s "-screen 0 1280x800x24" .venv/bin/fabricdiffusion app --frames 40 --screenshot out/app_default.png && \
		.venv/bin/fabricdiffusion render --out out/renders; \
	fi

test: setup
	@.venv/bin/python -m pytest -q

# The edit-test loop: everything but the tests marked slow (rendering, training, the CLI and the app).
test-fast: setup
	@.venv/bin/python -m pytest -q -m "not slow"

# Bad inputs (tests/fuzz/cases.py, about 1,000, each in a subprocess with a timeout) and kill -9 at 20 random
# points of every write that replaces an output. Not part of `make test` (a seeded subset is).
fuzz: setup
	@PYTHONPATH=. .venv/bin/python tests/fuzz/fuzz.py
	@PYTHONPATH=. .venv/bin/python tests/fuzz/kill.py --points 20

bench: setup
	@PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_viewport.py

bench-app: setup
	@xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python tests/benchmarks/bench_app.py

bench-memory: setup
	@xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python tests/benchmarks/bench_app_memory.py --captures 100

bench-cycles: setup
	@test -x .venv-bpy/bin/python || (python3.11 -m venv .venv-bpy && .venv-bpy/bin/pip install -q "bpy==5.0.1" "numpy<2")
	@PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_cycles_reference.py
