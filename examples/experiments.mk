# An experiment batch as file targets: MSE_norm vs number of traces, seeds x trace counts.
# Make reruns only what is out of date: change SEEDS, add a trace count, or touch the recording.
#
#   make experiments                                   # simulated "table" teacher (default)
#   make experiments GT=laptop RECORDING=../shared/data/ferl/ros2/laptop
#   make experiments GT=between_objects RECORDING=../shared/data/ferl/ros2/betweenobjects \
#        SCENE=examples/scenes/between_objects.yaml
FERLCTL ?= .venv/bin/ferlctl
GT ?= table
SCENE ?= examples/scenes/laptop.yaml
TRACES ?= 1 2 3 5 10
SEEDS ?= 0-4
SUBSPACE ?= $(OUT)/subspace.json
OUT ?= build/experiments/$(GT)
RECORDING ?= $(OUT)/simulated.mcap

states := $(OUT)/states.parquet
features := $(foreach n,$(TRACES),$(OUT)/traces-$(n)/features)

.PHONY: all
all: $(OUT)/report/report.json

$(OUT)/simulated.mcap: $(SCENE)
	$(FERLCTL) simulate traces --gt $(GT) --scene $(SCENE) -n 20 --seed 0 -o $@

$(OUT)/traces.parquet: $(RECORDING) $(SCENE)
	$(FERLCTL) ingest $(RECORDING) --scene $(SCENE) -o $@

$(states): $(OUT)/traces.parquet
	$(FERLCTL) states $< -o $@

$(OUT)/testset.parquet: $(SCENE)
	$(FERLCTL) testset --scene $(SCENE) -n 10000 --seed 0 -o $@

# the input subspace is chosen once, on all traces (a single trace cannot be split in halves)
$(OUT)/subspace.json: $(states)
	$(FERLCTL) select-subspace $(states) --seeds 0-9 -o $@

# one seed writes a FEATURE_DIR, several an ensemble folder: evaluate takes either
$(OUT)/traces-%/features: $(states) $(SUBSPACE)
	$(FERLCTL) learn-feature $(states) --traces $* --seeds $(SEEDS) --subspace-from $(SUBSPACE) --force -o $@

$(OUT)/report/report.json: $(features) $(OUT)/testset.parquet
	$(FERLCTL) evaluate $(features) --gt $(GT) \
	  --testset $(OUT)/testset.parquet -o $(OUT)/report
