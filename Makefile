# Balance-control FMU toolchain. `make help` lists the targets.
# Every target creates the Python environment (.venv, from pyproject.toml) when it is missing.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
BUILD := build
FMU_MODELS := BlockPerson BlockPersonDrivenPlatform
FMUS := $(FMU_MODELS:%=$(BUILD)/fmu/%.fmu)
# the same plants as FMI 3.0 FMUs (the pipeline uses the FMI 2.0 ones)
FMUS3 := $(FMU_MODELS:%=$(BUILD)/fmu/fmi3/%.fmu)
# the SNS controller FMU of the fsa experiment (default reading), in both FMI versions
CONTROLLERS := $(BUILD)/fmu/SNSController.fmu $(BUILD)/fmu/fmi3/SNSController.fmu

.DEFAULT_GOAL := help
.PHONY: help setup fmu check-fmu reference test test-fast lint clean pipeline bench analysis pso report replicate compare screen search ssp

help: ## list the targets
	@grep -E '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  %-12s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

setup: $(STAMP) ## create the Python environment (.venv) from pyproject.toml

# What each FMU is built from comes from the project's one sources authority (fmu/sources.py), which the
# FMUs' own staleness digest uses too: `python -m fmu sources` lists the Modelica library and the builder's
# import closure (FMU_BUILDER_SOURCES), `python -m pipeline makefile --controller` the controller command's
# (CONTROLLER_SOURCES). Each list is a makefile that remakes itself when a file or folder it lists changes
# (a new import can only come from an edit to a listed file). Only the goals that build read them.
FMU_SOURCES_MK := $(BUILD)/fmu/sources.mk
CONTROLLER_MK := $(BUILD)/fmu/controller.mk
NO_SOURCES_GOALS := help setup clean lint test test-fast reference
ifneq ($(filter-out $(NO_SOURCES_GOALS),$(or $(MAKECMDGOALS),$(.DEFAULT_GOAL))),)
$(FMU_SOURCES_MK): $(STAMP)
	$(PY) -m fmu sources --makefile $@
include $(FMU_SOURCES_MK)
endif
ifneq ($(filter fmu check-fmu ssp $(CONTROLLERS) $(BUILD)/ssp/%,$(MAKECMDGOALS)),)
$(CONTROLLER_MK): $(STAMP)
	$(PY) -m pipeline makefile --controller --force --out $@
include $(CONTROLLER_MK)
endif

$(BUILD)/fmu/%.fmu: $(FMU_BUILDER_SOURCES) $(STAMP)
	$(PY) -m fmu build --model $* --force --out $(BUILD)/fmu

$(BUILD)/fmu/fmi3/%.fmu: $(FMU_BUILDER_SOURCES) $(STAMP)
	$(PY) -m fmu build --fmi 3 --model $* --force --out $(BUILD)/fmu/fmi3

# the controller's sources include the builder's modules it runs; the Modelica library reaches it through
# the plant FMU
$(BUILD)/fmu/SNSController.fmu: $(BUILD)/fmu/BlockPerson.fmu $(CONTROLLER_SOURCES)
	$(PY) -m pipeline build-controller --force --plant $(BUILD)/fmu/BlockPerson.fmu --out $(BUILD)/fmu

$(BUILD)/fmu/fmi3/SNSController.fmu: $(BUILD)/fmu/BlockPerson.fmu $(CONTROLLER_SOURCES)
	$(PY) -m pipeline build-controller --fmi 3 --force --plant $(BUILD)/fmu/BlockPerson.fmu --out $(BUILD)/fmu/fmi3

fmu: $(FMUS) $(FMUS3) $(CONTROLLERS) ## build the plant and SNS controller FMUs (FMI 2.0 in build/fmu/, FMI 3.0 in build/fmu/fmi3/)

check-fmu: $(FMUS) $(FMUS3) $(CONTROLLERS) ## validate both FMI versions' FMUs, measure their accuracy, run their conformance tests
	$(PY) -m fmu check $(FMUS) $(FMUS3) $(CONTROLLERS)
	$(PY) -m fmu accuracy $(BUILD)/fmu/BlockPerson.fmu --force --out $(BUILD)/fmu/accuracy.json
	$(PY) -m fmu accuracy $(BUILD)/fmu/fmi3/BlockPerson.fmu --force --out $(BUILD)/fmu/fmi3/accuracy.json
	$(PY) -m pytest -q tests/fmu

reference: $(STAMP) ## regenerate the plant's reference CSV (CVODES) shipped in modelica/ (explicit only)
	$(PY) -m fmu reference

PROFILE ?= paper
RUN := $(BUILD)/pipeline/$(PROFILE)
PROFILE_FILE := $(firstword $(wildcard pipeline/study/profiles/$(PROFILE).toml) $(PROFILE))
PLANT := $(BUILD)/fmu/BlockPerson.fmu
DRIVEN := $(BUILD)/fmu/BlockPersonDrivenPlatform.fmu
# the steps' rules come from the manifest (pipeline/manifest): each target depends on its input files and
# on the sources whose code computes it; `python -m pipeline step` runs one and records its inputs' digest.
# The rules remake themselves when a source of a step (or of the command writing them) changes.
STEPS_MK := $(BUILD)/pipeline/steps.mk
# CLUSTER=local or CLUSTER=tcp://HOST:PORT (tls://): the steps that take --cluster run their work on Dask
# (docs/cluster.md); where they ran changes neither their results nor whether those are current
CLUSTER ?=
CLUSTER_OPTION := $(if $(CLUSTER),--cluster $(CLUSTER))
# read (and so written) only for the goals that run steps
ifneq ($(filter pipeline report analysis pso replicate compare screen $(BUILD)/pipeline/%,$(MAKECMDGOALS)),)
$(STEPS_MK): $(STAMP)
	$(PY) -m pipeline makefile --force --out $@
include $(STEPS_MK)
endif
REPORT := $(STEP_report)

replicate: $(STEP_replication) ## the replication scorecard of PROFILE (the study's claims, our PSO over its seeds)

compare: $(STEP_optimizers) ## PSO against CMA-ES on equal budgets over seeds (PROFILE's [comparison])

screen: $(STEP_screening) ## the scorecard's sensitivity to the open choices (Morris, Sobol')

search: $(FMUS) ## search the open choices for readings that pass the scorecard (explicit only; slow)
	$(PY) -m pipeline search --profile $(PROFILE) --fmu $(PLANT) --resume --out $(BUILD)/search/$(PROFILE) $(CLUSTER_OPTION)

# the designs the profile has optimized so far (PSO, study and co-activation costs) join the FSA design
SSP_PARAMS := $(wildcard $(RUN)/opt/best_params.json $(RUN)/opt_coactivation/best_params.json)

$(BUILD)/ssp/BalanceStudy.ssp: $(FMUS) $(CONTROLLER_SOURCES) $(SSP_PARAMS)
	$(PY) -m pipeline export-ssp --force --fmu $(PLANT) $(SSP_PARAMS:%=--params %) --out $@

ssp: $(BUILD)/ssp/BalanceStudy.ssp ## the closed loop as an SSP package (FSA, and PROFILE's PSO designs once optimized)

analysis: $(STEP_analysis_pre) ## pre-PSO analysis: Peterka's protocol, human data, IC fit, linearizations

pso: $(STEP_opt) $(STEP_opt_coactivation) ## both two-stage optimizations of PROFILE

report: $(REPORT) ## the report of PROFILE (runs every step it needs)

pipeline: $(REPORT) ## run the whole study (PROFILE=paper|quick; CLUSTER=local|tcp://HOST:PORT: on Dask): build/pipeline/PROFILE/report/index.html
	@echo "report: $(REPORT), numbers: $(RUN)/results.json"

bench: $(FMUS) ## benchmark the evaluation paths, Peterka's protocol and the paper PSO (build/bench/results.json)
	$(PY) -m analysis bench --force --fmu $(PLANT) --driven-fmu $(DRIVEN) --out $(BUILD)/bench/results.json --full

test: $(STAMP) ## run all tests (builds what they need)
	$(PY) -m pytest

test-fast: $(STAMP) ## the unit tier: every test not marked slow (no end-to-end, wheel, cluster, browser, valgrind)
	$(PY) -m pytest -m "not slow"

lint: $(STAMP) ## static checks (ruff)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

clean: ## remove build outputs (keeps .venv)
	rm -rf $(BUILD)
