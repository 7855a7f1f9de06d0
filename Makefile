# nao_gpdm developer entry points. `make demo` and `make test` create .venv on first use.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# Rewritten whenever the build description or the pins change, so those reinstall.
STAMP := $(VENV)/.nao_gpdm-installed
EXTRAS := ros,plot,test

# DDS stays on this machine; tests that start ROS pick their own ROS_DOMAIN_ID too.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
ROS_DOMAIN_ID ?= 71
export ROS_DOMAIN_ID
# The tests' fits are small, and two test processes share 2 cores: multi-threaded
# OpenBLAS made them 10-100x slower here (measured), one thread each is fastest.
test: export OPENBLAS_NUM_THREADS := 1
test: export OMP_NUM_THREADS := 1

.PHONY: venv test demo study lint typecheck format bench constraints clean distclean

venv: $(STAMP)

$(STAMP): setup.py setup.cfg package.xml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade -c constraints.txt pip
	$(BIN)/python -m pip install -c constraints.txt -e '.[$(EXTRAS)]'
	touch $@

# pytest exits 5 when it collected nothing: that is a failure here, not a pass.
test: venv
	@$(BIN)/python --version
	$(BIN)/python -m pytest -q test; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	exit $$rc

demo: venv
	$(BIN)/nao-gpdm demo

# The paper's kernel study, kept in docs/results/: the shipped bags (shipped/), then
# the real recordings beside the clone (real/: the Webots walk and side step at
# their 25 Hz keyframe rate, CMU subject 07's walks 01 and 02). About 6 and 1
# minutes on 2 cores; STUDY_ARGS go to both (e.g. STUDY_ARGS="-I 10" for a quick
# look). Figures: nao-gpdm study --out study_output.
STUDY_DATA ?= ../shared/data
study: venv
	$(BIN)/nao-gpdm study bags/walk_forward bags/lateral_walk bags/hand_wave \
		--out docs/results/shipped --no-figures $(STUDY_ARGS)
	$(BIN)/nao-gpdm study $(STUDY_DATA)/webots_nao/Forwards50.motion \
		$(STUDY_DATA)/webots_nao/SideStepLeft.motion $(STUDY_DATA)/cmu_mocap/07_01.amc \
		$(STUDY_DATA)/cmu_mocap/07_02.amc --rate 25 \
		--out docs/results/real --no-figures $(STUDY_ARGS)

lint: venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The core package's type annotations (settings in setup.cfg).
typecheck: venv
	$(BIN)/mypy nao_gpdm

format: venv
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# benchmarks/_*.py are their helpers, not benchmarks.
bench: venv
	@set -e; found=0; for f in benchmarks/[!_]*.py; do \
		[ -e "$$f" ] || continue; found=1; \
		echo "== $$f"; $(BIN)/python "$$f"; \
	done; \
	if [ $$found -eq 0 ]; then echo "make bench: no benchmarks/*.py" >&2; exit 1; fi

# Pins every distribution installed in .venv (the ones a wheel installed, not the
# metadata folders that ROS wheels carry inside them), except this project.
constraints:
	@test -x $(BIN)/python || { echo "make constraints: no $(VENV); run make venv" >&2; exit 1; }
	$(BIN)/python -c 'import importlib.metadata as md, re; \
	rows = sorted({(d.metadata["Name"], d.version) for d in md.distributions() \
	if d.read_text("INSTALLER") is not None \
	and re.sub(r"[-_.]+", "-", d.metadata["Name"]).lower() != "nao-gpdm"}, \
	key=lambda r: r[0].lower()); \
	print("# Exact versions the project was tested with; regenerate with make constraints."); \
	print("\n".join(f"{n}=={v}" for n, v in rows))' > constraints.txt.new
	if cmp -s constraints.txt.new constraints.txt; then rm constraints.txt.new; \
	else mv constraints.txt.new constraints.txt; fi

clean:
	rm -rf build dist install log .pytest_cache .ruff_cache demo_output study_output *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
