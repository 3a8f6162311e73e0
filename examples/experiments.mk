# One experiment batch as file targets: MSE_norm vs number of traces, seeds x trace counts, for a
# single ground truth. A thin front end of experiments/ferl.mk (see experiments/README.md): every
# parameter is part of what make compares, so changing SEEDS, TRACES, EPOCHS, RECORDING or SCENE
# rebuilds exactly what it affects, and a rerun with the same settings does nothing.
#
#   make experiments                                   # simulated "table" teacher (default)
#   make experiments GT=laptop RECORDING=../shared/data/ferl/ros2/laptop
#   make experiments GT=between_objects RECORDING=../shared/data/ferl/ros2/betweenobjects \
#        SCENE=examples/scenes/between_objects.yaml
#
# Results go under $(RUNS)/$(GT)/ (runs/experiments/ by default); the paper's whole feature study
# is `make paper-features` (experiments/paper.mk).
GT ?= table
SCENE ?= examples/scenes/laptop.yaml
TRACES ?= 1 2 3 5 10
SEEDS ?= 0-4
RUNS ?= runs/experiments
# empty: simulate 20 traces of the ground truth (ferlctl simulate traces)
RECORDING ?=

STUDIES := $(GT)
$(GT).gt := $(GT)
$(GT).recording := $(RECORDING)
$(GT).scene := $(SCENE)

.DEFAULT_GOAL := all
include $(dir $(lastword $(MAKEFILE_LIST)))../experiments/ferl.mk

.PHONY: all
all: $(GT)
