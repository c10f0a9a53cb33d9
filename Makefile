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
MODELICA_SOURCES := $(shell find modelica -name '*.mo' -o -name 'package.order')
FMU_BUILDER_SOURCES := $(shell find fmu -name '*.py' -o -name '*.c' -o -name '*.h')
# the SNS controller FMU of the fsa experiment (default reading), in both FMI versions
CONTROLLERS := $(BUILD)/fmu/SNSController.fmu $(BUILD)/fmu/fmi3/SNSController.fmu
CONTROLLER_SOURCES := $(shell find pipeline/sns pipeline/cosim -name '*.py' -o -name '*.toml')

.DEFAULT_GOAL := help
.PHONY: help setup fmu check-fmu reference test lint clean pipeline bench analysis pso report replicate compare screen search ssp

help: ## list the targets
	@grep -E '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  %-12s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

setup: $(STAMP) ## create the Python environment (.venv) from pyproject.toml

$(BUILD)/fmu/%.fmu: $(MODELICA_SOURCES) $(FMU_BUILDER_SOURCES) $(STAMP)
	$(PY) -m fmu build --model $* --out $(BUILD)/fmu

$(BUILD)/fmu/fmi3/%.fmu: $(MODELICA_SOURCES) $(FMU_BUILDER_SOURCES) $(STAMP)
	$(PY) -m fmu build --fmi 3 --model $* --out $(BUILD)/fmu/fmi3

$(BUILD)/fmu/SNSController.fmu: $(BUILD)/fmu/BlockPerson.fmu $(FMU_BUILDER_SOURCES) $(CONTROLLER_SOURCES)
	$(PY) -m fmu build-controller --plant $(BUILD)/fmu/BlockPerson.fmu --out $(BUILD)/fmu

$(BUILD)/fmu/fmi3/SNSController.fmu: $(BUILD)/fmu/BlockPerson.fmu $(FMU_BUILDER_SOURCES) $(CONTROLLER_SOURCES)
	$(PY) -m fmu build-controller --fmi 3 --plant $(BUILD)/fmu/BlockPerson.fmu --out $(BUILD)/fmu/fmi3

fmu: $(FMUS) $(FMUS3) $(CONTROLLERS) ## build the plant and SNS controller FMUs (FMI 2.0 in build/fmu/, FMI 3.0 in build/fmu/fmi3/)

check-fmu: $(FMUS) $(FMUS3) $(CONTROLLERS) ## validate both FMI versions' FMUs, measure their accuracy, run their conformance tests
	$(PY) -m fmu check $(FMUS) $(FMUS3) $(CONTROLLERS)
	$(PY) -m fmu accuracy $(BUILD)/fmu/BlockPerson.fmu --out $(BUILD)/fmu/accuracy.json
	$(PY) -m fmu accuracy $(BUILD)/fmu/fmi3/BlockPerson.fmu --out $(BUILD)/fmu/fmi3/accuracy.json
	$(PY) -m pytest -q tests/fmu

reference: $(STAMP) ## regenerate the plant's reference CSV (CVODES) shipped in modelica/ (explicit only)
	$(PY) -m fmu reference

PROFILE ?= paper
RUN := $(BUILD)/pipeline/$(PROFILE)
PROFILE_FILE := $(firstword $(wildcard pipeline/optimize/profiles/$(PROFILE).toml) $(PROFILE))
PLANT := $(BUILD)/fmu/BlockPerson.fmu
DRIVEN := $(BUILD)/fmu/BlockPersonDrivenPlatform.fmu
# make reruns a step when its inputs changed: simulate and frequency replace their earlier results
# (--force); optimize continues its checkpoints (--resume), and refuses ones from other settings
SIM := $(PY) -m pipeline simulate --profile $(PROFILE) --fmu $(PLANT) --force
OPT := $(PY) -m pipeline optimize --profile $(PROFILE) --fmu $(PLANT) --resume
FREQ := $(PY) -m analysis frequency --profile $(PROFILE) --fmu $(DRIVEN) --force

$(RUN)/check/accuracy.json: $(FMUS)
	$(PY) -m fmu check $(FMUS)
	$(PY) -m fmu accuracy $(PLANT) --out $@

$(RUN)/runs/passive/summary.json: $(PLANT) $(PROFILE_FILE) $(RUN)/check/accuracy.json
	$(SIM) --controller passive --out $(@D)

$(RUN)/runs/fsa/summary.json: $(PLANT) $(PROFILE_FILE) $(RUN)/check/accuracy.json
	$(SIM) --out $(@D)

$(RUN)/analysis_pre/comparison.json: $(DRIVEN) $(PROFILE_FILE) $(RUN)/check/accuracy.json
	$(FREQ) --out $(@D)

$(RUN)/opt/stage_tonic.json: $(PLANT) $(PROFILE_FILE) $(RUN)/check/accuracy.json
	$(OPT) --stage tonic --out $(@D)

$(RUN)/opt/result.json: $(RUN)/opt/stage_tonic.json
	$(OPT) --stage synapses --out $(@D)

$(RUN)/opt_coactivation/result.json: $(PLANT) $(PROFILE_FILE) $(RUN)/check/accuracy.json
	$(OPT) --cost coactivation --out $(@D)

$(RUN)/runs/pso/summary.json: $(RUN)/opt/result.json
	$(SIM) --params $(RUN)/opt/best_params.json --out $(@D)

$(RUN)/runs/pso_coactivation/summary.json: $(RUN)/opt_coactivation/result.json
	$(SIM) --params $(RUN)/opt_coactivation/best_params.json --out $(@D)

$(RUN)/analysis_post/comparison.json: $(RUN)/opt/result.json $(DRIVEN)
	$(FREQ) --params $(RUN)/opt/best_params.json --out $(@D)

$(RUN)/analysis_study/comparison.json: $(DRIVEN) $(PROFILE_FILE) $(RUN)/check/accuracy.json
	$(FREQ) --study-values pso --out $(@D)

$(RUN)/replication/scorecard.json: $(RUN)/opt/result.json
	$(PY) -m pipeline replicate --profile $(PROFILE) --fmu $(PLANT) --opt $(RUN)/opt --more-seeds $(RUN)/seeds --force --out $(@D)

# PSO against CMA-ES over the profile's [comparison] seeds and budgets; the PSO runs of the replication's seeds
# at the full budget are the same runs and are reused
$(RUN)/optimizers/comparison.json: $(RUN)/replication/scorecard.json
	$(PY) -m pipeline compare-optimizers --profile $(PROFILE) --fmu $(PLANT) --reuse $(RUN)/opt $(RUN)/seeds --out $(@D)

$(RUN)/screening/sensitivity.json: $(PLANT) $(PROFILE_FILE) $(RUN)/check/accuracy.json
	$(PY) -m pipeline screen --profile $(PROFILE) --fmu $(PLANT) --force --out $(@D)

$(RUN)/network.svg: $(STAMP)
	$(PY) -m pipeline network --diagram $@

$(BUILD)/pipeline/report/index.html: $(RUN)/runs/passive/summary.json $(RUN)/runs/fsa/summary.json \
		$(RUN)/analysis_pre/comparison.json $(RUN)/runs/pso/summary.json $(RUN)/runs/pso_coactivation/summary.json \
		$(RUN)/analysis_post/comparison.json $(RUN)/analysis_study/comparison.json $(RUN)/network.svg \
		$(RUN)/replication/scorecard.json $(RUN)/optimizers/comparison.json \
		$(RUN)/screening/sensitivity.json
	$(PY) -m analysis report --run-dir $(RUN) --out $(@D) --results $(BUILD)/pipeline/results.json

replicate: $(RUN)/replication/scorecard.json ## the replication scorecard of PROFILE (the study's claims, our PSO over its seeds)

compare: $(RUN)/optimizers/comparison.json ## PSO against CMA-ES on equal budgets over seeds (PROFILE's [comparison])

screen: $(RUN)/screening/sensitivity.json ## the scorecard's sensitivity to the open choices (Morris, Sobol')

search: $(FMUS) ## search the open choices for readings that pass the scorecard (explicit only; slow)
	$(PY) -m pipeline search --profile $(PROFILE) --fmu $(PLANT) --resume --out $(BUILD)/search/$(PROFILE)

# the designs the profile has optimized so far (PSO, study and co-activation costs) join the FSA design
SSP_PARAMS := $(wildcard $(RUN)/opt/best_params.json $(RUN)/opt_coactivation/best_params.json)

$(BUILD)/ssp/BalanceStudy.ssp: $(FMUS) $(CONTROLLER_SOURCES) $(SSP_PARAMS)
	$(PY) -m pipeline export-ssp --fmu $(PLANT) $(SSP_PARAMS:%=--params %) --out $@

ssp: $(BUILD)/ssp/BalanceStudy.ssp ## the closed loop as an SSP package (FSA, and PROFILE's PSO designs once optimized)

analysis: $(RUN)/analysis_pre/comparison.json ## pre-PSO analysis: Peterka's protocol, human data, IC fit, linearizations

pso: $(RUN)/opt/result.json $(RUN)/opt_coactivation/result.json ## both two-stage optimizations of PROFILE

report: $(BUILD)/pipeline/report/index.html ## the report (runs every step it needs)

pipeline: $(BUILD)/pipeline/report/index.html ## run the whole study (PROFILE=paper|quick): build/pipeline/report/index.html
	@echo "report: $(BUILD)/pipeline/report/index.html, numbers: $(BUILD)/pipeline/results.json"

bench: $(FMUS) ## benchmark the evaluation paths, Peterka's protocol and the paper PSO (build/bench/results.json)
	$(PY) -m pipeline bench --fmu $(PLANT) --driven-fmu $(DRIVEN) --out $(BUILD)/bench/results.json --full

test: $(STAMP) ## run all tests (builds what they need)
	$(PY) -m pytest

lint: $(STAMP) ## static checks (ruff)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

clean: ## remove build outputs (keeps .venv)
	rm -rf $(BUILD)
