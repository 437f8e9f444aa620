# The two commands of the README, plus the benchmarks (long; not part of the tests).
.PHONY: setup run test bench bench-app bench-cycles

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

bench: setup
	@PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_viewport.py

bench-app: setup
	@xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python tests/benchmarks/bench_app.py

bench-cycles: setup
	@test -x .venv-bpy/bin/python || (python3.11 -m venv .venv-bpy && .venv-bpy/bin/pip install -q "bpy==5.0.1" "numpy<2")
	@PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_cycles_reference.py
