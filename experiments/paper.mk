# The paper's feature study (FERL, HRI 2021, Sec. 5 / appendix): N = 1..10 traces x 10 seeds,
# learn -> evaluate per feature, one report per feature and an index page.
#
#   make -f experiments/paper.mk paper-features                 # everything, serial
#   make -f experiments/paper.mk -j 2 paper-features            # two trainings at a time
#   make -f experiments/paper.mk paper-features SEEDS=0-4 TRACES="1 5 10" EPOCHS=20
#   make -f experiments/paper.mk laptop laptop.recording=$(DATA)/ros1/laptop
#   make -f experiments/paper.mk paper-features CONFIG=mylab.mk  # a lab's own recordings
#
# (the top-level Makefile has `make paper-features`, which sets up .venv first)
_paper_dir := $(dir $(lastword $(MAKEFILE_LIST)))
DATA ?= ../shared/data/ferl
SCENES ?= $(_paper_dir)../examples/scenes

# the shared real traces (rosbag2 recordings of the published FERL traces)
STUDIES ?= laptop coffee proxemics between_objects between_objects_rated between_objects_distances \
  between_objects_rated_distances table
laptop.recording ?= $(DATA)/ros2/laptop
laptop.scene ?= $(SCENES)/laptop.yaml
coffee.recording ?= $(DATA)/ros2/coffee
coffee.scene ?= $(SCENES)/laptop.yaml
proxemics.recording ?= $(DATA)/ros2/proxemics
proxemics.scene ?= $(SCENES)/laptop.yaml
between_objects.recording ?= $(DATA)/ros2/betweenobjects
between_objects.scene ?= $(SCENES)/between_objects.yaml
between_objects.note ?= without start/end labels: the shared recordings have none (between_objects_rated is the same traces rated)
# the same traces with start/end ratings on the paper's 0-10 scale from a simulated rater (ferlctl rate)
between_objects_rated.gt ?= between_objects
between_objects_rated.recording ?= $(DATA)/ros2/betweenobjects
between_objects_rated.scene ?= $(SCENES)/between_objects.yaml
between_objects_rated.rate ?= yes
between_objects_rated.note ?= with start/end ratings (0-10) of every trace from a simulated rater: the ground truth at its first and last state, rounded (ferlctl rate)
# the same two on the EE's distances to the objects (README "learn-feature")
between_objects_distances.gt ?= between_objects
between_objects_distances.recording ?= $(DATA)/ros2/betweenobjects
between_objects_distances.scene ?= $(SCENES)/between_objects.yaml
between_objects_distances.subspace ?= ee_distances
between_objects_distances.note ?= unrated, on ee_distances (the end effector distance to each object over the table plane)
between_objects_rated_distances.gt ?= between_objects
between_objects_rated_distances.recording ?= $(DATA)/ros2/betweenobjects
between_objects_rated_distances.scene ?= $(SCENES)/between_objects.yaml
between_objects_rated_distances.rate ?= yes
between_objects_rated_distances.subspace ?= ee_distances
between_objects_rated_distances.note ?= rated (ferlctl rate), on ee_distances
# the simulated teacher of the table feature: 20 traces, seed 0
table.recording ?=
table.scene ?= $(SCENES)/laptop.yaml
table.simulate ?= -n 20 --seed 0
table.note ?= simulated traces (ferlctl simulate traces --gt table)

# The appendix's 36-D study (Fig. "36D"): the features on positions + EE rotation (27 + 9 columns),
# without the subspace heuristic (one network on all 36) and with it (the paper's: 10 epochs on half
# the traces per candidate, positions or ee_rotation, the lower held-out loss wins; single split). The
# trace check is off, as in the paper. Its studies are <feature>_36d and <feature>_36d_heuristic in
# $(RUNS)/appendix-36d/ (index.html there). It is part of paper-features unless PAPER_36D=no, or a
# CONFIG (a lab's own studies) is given and does not set PAPER_36D = yes. The appendix studies read
# their feature's variables when used, so a CONFIG that moves laptop.recording moves laptop_36d's too.
APPENDIX ?= laptop coffee proxemics between_objects table
PAPER_36D ?= $(if $(CONFIG),no,yes)
# $1 feature, $2 appendix study: the feature's data, read when used
define appendix_data
$2.gt ?= $$(or $$($1.gt),$1)
$2.recording ?= $$($1.recording)
$2.scene ?= $$($1.scene)
$2.simulate ?= $$($1.simulate)
$2.learn ?= --contradicting off
endef
define appendix_study
$(call appendix_data,$1,$1_36d)
$(call appendix_data,$1,$1_36d_heuristic)
$1_36d.subspace ?= positions+ee_rotation
$1_36d.note ?= 36-D (positions + ee_rotation), without the subspace heuristic
$1_36d_heuristic.subspace ?= auto
$1_36d_heuristic.select ?= --candidates positions,ee_rotation --selection-folds 1
$1_36d_heuristic.note ?= 36-D with the subspace heuristic of the paper: positions or ee_rotation, one held-out half
endef
$(foreach f,$(APPENDIX),$(eval $(call appendix_study,$f)))
appendix_studies := $(foreach f,$(APPENDIX),$f_36d $f_36d_heuristic)
INDEX_LINKS ?= $(if $(filter yes,$(PAPER_36D)),The_appendix_36-D_study_with_and_without_the_subspace_heuristic|appendix-36d/index.html)

include $(_paper_dir)ferl.mk
include $(_paper_dir)rewards.mk

.DEFAULT_GOAL := paper-features
.PHONY: paper-features paper-rewards paper-36d
$(if $(filter-out yes no,$(PAPER_36D)),$(error PAPER_36D=$(PAPER_36D): choose yes or no))
paper-features: $(RUNS)/index.html $(if $(filter yes,$(PAPER_36D)),paper-36d)
# the appendix study as a batch of its own (the same rules, its own folder and index)
paper-36d:
	+$(MAKE) --no-print-directory -f $(_paper_dir)paper.mk STUDIES="$(appendix_studies)" PAPER_36D=no \
	  RUNS=$(RUNS)/appendix-36d $(RUNS)/appendix-36d/index.html
# the reward comparison: 3 tasks x FERL / ME-IRL x N = 1..10 x 10 seeds (experiments/rewards.mk)
paper-rewards: $(RUNS)/rewards/index.html
