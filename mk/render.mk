# Rendering for `gaitctl sim --video FILE` (headless: EGL, Mesa's surfaceless platform) and
# `gaitctl sim --viewer` (GLFW window). MuJoCo 2.2.2's renderer loads the OpenGL functions itself
# at run time (dlopen + eglGetProcAddress/glXGetProcAddress), so gaitctl links only the context
# libraries, libEGL (Debian libegl-dev) and libglfw (libglfw3-dev), and libOpenGL (libopengl-dev,
# libglvnd) for glGetString. ffmpeg encodes.
#   make bench-render    render cost per frame, and the simulation's wall time with and without it
CLI_LDLIBS += -lEGL -lOpenGL -lglfw

.PHONY: bench-render
BENCH_TARGETS += bench-render
BENCH_RENDER_DIR := $(BUILD)/bench-render
BENCH_RENDER_SIM := --planner alip --stand --duration 3 --push 1.0,60,0,0.3
bench-render: $(BUILD)/gaitctl
	@mkdir -p $(BENCH_RENDER_DIR)
	@echo "== gaitctl sim $(BENCH_RENDER_SIM) (no rendering)"
	@$(abspath $(BUILD)/gaitctl) sim $(BENCH_RENDER_SIM) 2>/dev/null | grep -E '^sim:'
	@for size in 320x240 640x480 1280x720; do \
	  echo "== gaitctl sim $(BENCH_RENDER_SIM) --video $(BENCH_RENDER_DIR)/stand-$$size.mp4 --fps 30 --size $$size"; \
	  $(abspath $(BUILD)/gaitctl) sim $(BENCH_RENDER_SIM) --video $(BENCH_RENDER_DIR)/stand-$$size.mp4 --fps 30 --size $$size 2>&1 \
	    | grep -E '^(sim:|gaitctl sim: (wrote|--video))'; \
	done
