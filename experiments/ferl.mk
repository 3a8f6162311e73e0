# FERL experiment batches as file targets, incremental in inputs *and* parameters.
#
# Every artefact lives under $(RUNS)/<study>/ (runs/ by default, never the source tree):
#
#   <study>/simulated.mcap       simulated recording (studies without a recording)
#   <study>/traces.parquet       ferlctl ingest          <- recording files, scene, ingest.params
#   <study>/states.parquet       ferlctl states
#   <study>/ratings.csv          ferlctl rate            (studies with <study>.rate: simulated 0-10 ratings)
#   <study>/testset.parquet      ferlctl testset         <- scene, testset.params
#   <study>/subspace.json        ferlctl select-subspace (all traces; used by the 1-trace runs)
#   <study>/traces-N/seed-S/     ferlctl learn-feature   <- states, learn.params (N, S in the path);
#                                GRAIN=ensemble: one run per N trains all seeds, GRAIN=seed one per seed
#   <study>/report/              ferlctl evaluate of every N x seed <- features, testset, report.params
#   <study>/subspace-tally.json  how often automatic selection chose the ground truth's subspace
#   index.html, index.md         one page linking the per-study reports
#
# Parameters that are not in a path are written to <study>/*.params by $(call stamp,...) when
# make reads this file; a .params file is rewritten only when its content changes, so its time
# changes exactly when a parameter does, and make rebuilds what depends on it, and only that.
#
# A study is a name in STUDIES with variables <study>.gt, <study>.recording (empty: simulated),
# <study>.scene and optionally <study>.ingest (extra ingest options, e.g. --topic, --segments),
# <study>.simulate (simulate options), <study>.traces, <study>.seeds, <study>.note, <study>.subspace
# (instead of SUBSPACE), <study>.select (selection options for learn-feature and select-subspace, e.g.
# --candidates positions,ee_rotation --selection-folds 1), <study>.learn (more learn-feature options), and for start/end
# ratings either <study>.ratings (a ratings CSV of the lab's) or <study>.rate = yes (the simulated rater:
# ferlctl rate --gt <gt>), both passed to learn-feature and select-subspace as --ratings.
# CONFIG=lab.mk is included after the defaults and may redefine all of them (see README.md).

FERLCTL ?= .venv/bin/ferlctl
PYTHON ?= .venv/bin/python
RUNS ?= runs
LAUNCH ?=
# N = 1..10 traces, 10 seeds each (SEEDS: 0, 0,3,5 or 0-9)
TRACES ?= 1 2 3 4 5 6 7 8 9 10
SEEDS ?= 0-9
EPOCHS ?= 100
# auto: per-run held-out selection (runs with one trace reuse <study>/subspace.json); or e.g. positions
SUBSPACE ?= auto
SELECT_SEEDS ?= 0-9
LEARN_ARGS ?=
TESTSET_N ?= 10000
TESTSET_SEED ?= 0
EVALUATE_ARGS ?=
# torch threads per learn-feature: empty = 1 under make -jN (N > 1), else ferlctl's default
THREADS ?=
# ensemble: one learn-feature per study and N trains all its seeds in one process (stacked members,
# same numbers as one run per seed, about 2x less time on a few cores); seed: one run per N and seed,
# the unit for a cluster (make -j 64 LAUNCH=srun ..., job arrays). A study with one seed is per seed.
GRAIN ?= ensemble
DATA ?= ../shared/data/ferl
# related pages listed under the index's table, as words text_with_underscores|href
INDEX_LINKS ?=

_here := $(dir $(lastword $(MAKEFILE_LIST)))
SCRIPTS ?= $(_here)../scripts

ifneq ($(CONFIG),)
include $(CONFIG)
endif
$(if $(filter-out ensemble seed,$(GRAIN)),$(error GRAIN=$(GRAIN): choose ensemble or seed))

STUDIES ?=

# ---- helpers -------------------------------------------------------------------------------
comma := ,
empty :=
space := $(empty) $(empty)
# 0-9,12 -> 0 1 2 ... 9 12
expand_seeds = $(foreach x,$(subst $(comma), ,$1),$(if $(findstring -,$x),$(shell seq $(subst -, ,$x)),$x))
# $(call sq,TEXT): TEXT for the inside of a single-quoted shell word (a note may say "the lab's")
sq = $(subst ','\'',$1)
# $(call stamp,FILE,CONTENT): write CONTENT to FILE only if it differs.
# Under make -n nothing is written: a stamp that would change becomes a forced target instead, so
# the dry run lists exactly what a real run would rebuild.
_flags := $(firstword $(MAKEFLAGS))
dry_run := $(if $(findstring -,$(_flags))$(findstring =,$(_flags)),,$(findstring n,$(_flags)))
# goals that build nothing record nothing either
_quiet_goals := list-targets list-prepare list-reward-targets help
dry_run := $(or $(dry_run),$(if $(MAKECMDGOALS),$(if $(filter-out $(_quiet_goals),$(MAKECMDGOALS)),,yes)))
_stamp_differs = $(shell [ "$$(cat '$1' 2>/dev/null)" = '$(call sq,$(strip $2))' ] || echo yes)
stamp = $(if $(dry_run),$(if $(call _stamp_differs,$1,$2),$(eval _changed_stamps += $1)),$(shell \
  mkdir -p $(dir $1) && if [ "$$(cat '$1' 2>/dev/null)" != '$(call sq,$(strip $2))' ]; then \
  printf '%s\n' '$(call sq,$(strip $2))' > '$1.tmp' && mv '$1.tmp' '$1'; fi))
# recipe-time (make -j is not visible to make 4.3 while it parses): --threads 1 under -jN, N > 1
jobs_threads = $$(case " $$MAKEFLAGS " in *" -j1 "*) ;; *" -j"*) echo --threads 1;; esac)
threads_arg = $(if $(THREADS),--threads $(THREADS),$(jobs_threads))
# the files a recording consists of (a rosbag2 directory or a folder of bags: every file in it)
recording_files = $(if $(wildcard $1/.),$(shell find $1 -type f | LC_ALL=C sort),$1)

gt_of = $(or $($1.gt),$1)
recording_of = $(or $($1.recording),$(RUNS)/$1/simulated.mcap)
traces_of = $(or $($1.traces),$(TRACES))
seeds_of = $(call expand_seeds,$(or $($1.seeds),$(SEEDS)))
ratings_of = $(or $($1.ratings),$(if $($1.rate),$(RUNS)/$1/ratings.csv))
ratings_arg = $(if $(call ratings_of,$1),--ratings $(call ratings_of,$1))
subspace_of = $(or $($1.subspace),$(SUBSPACE))
auto_of = $(filter auto,$(call subspace_of,$1))
features_of = $(foreach n,$(call traces_of,$1),$(foreach s,$(call seeds_of,$1),$(RUNS)/$1/traces-$n/seed-$s/feature.json))
grain = $(if $(and $(filter ensemble,$(GRAIN)),$(word 2,$(call seeds_of,$1))),ensemble,seed)
# one target per learn-feature run (per N, or per N and seed): the units of make -j and of a job array
run_targets_of = $(if $(filter ensemble,$(call grain,$1)),$(foreach n,$(call traces_of,$1),$(RUNS)/$1/traces-$n/seed-$(firstword \
  $(call seeds_of,$1))/feature.json),$(call features_of,$1))
feature_targets := $(foreach st,$(STUDIES),$(call features_of,$(st)))
run_targets := $(foreach st,$(STUDIES),$(call run_targets_of,$(st)))
report_targets := $(foreach st,$(STUDIES),$(RUNS)/$(st)/report/report.json)
prepare_targets := $(foreach st,$(STUDIES),$(RUNS)/$(st)/states.parquet $(RUNS)/$(st)/testset.parquet $(call ratings_of,$(st)) \
  $(if $(and $(call auto_of,$(st)),$(filter 1,$(call traces_of,$(st)))),$(RUNS)/$(st)/subspace.json))

# ---- per study rules ------------------------------------------------------------------------
# $1 study, $2 N, $3 seeds (0,1,2), $4 output folder: the targets' prerequisites and recipe
define learn_recipe
$(RUNS)/$1/states.parquet $(RUNS)/$1/learn.params $(call ratings_of,$1) \
  $(if $(and $(call auto_of,$1),$(filter 1,$2)),$(RUNS)/$1/subspace.json)
	$$(LAUNCH) $$(FERLCTL) learn-feature $(RUNS)/$1/states.parquet --traces $2 --seeds $3 $(call ratings_arg,$1) \
	  $(if $(call auto_of,$1),$(if $(filter 1,$2),--subspace-from $(RUNS)/$1/subspace.json,--subspace auto $($1.select)),--subspace $(call subspace_of,$1)) \
	  --epochs $(EPOCHS) $(LEARN_ARGS) $($1.learn) $$(threads_arg) -o $4
endef

# $1 study, $2 N, $3 seed
define feature_rule
$(RUNS)/$1/traces-$2/seed-$3/feature.json: $(call learn_recipe,$1,$2,$3,$(RUNS)/$1/traces-$2/seed-$3)
endef

# $1 study, $2 N: all seeds in one run, written as traces-N/seed-S (an ensemble folder). The first seed's
# feature.json (written first) is the run's target, the others follow it; a missing one forces the run.
# (Not a grouped target `&:`: make 4.3's dry run would then not list what depends on the other seeds.)
define ensemble_rule
$(RUNS)/$1/traces-$2/seed-$(firstword $(call seeds_of,$1))/feature.json: \
  $(if $(filter-out $(wildcard $(call ensemble_files,$1,$2)),$(call ensemble_files,$1,$2)),_ferl_force) \
  $(call learn_recipe,$1,$2,$(subst $(space),$(comma),$(call seeds_of,$1)),$(RUNS)/$1/traces-$2)
$(wordlist 2,$(words $(call seeds_of,$1)),$(call ensemble_files,$1,$2)): \
  $(RUNS)/$1/traces-$2/seed-$(firstword $(call seeds_of,$1))/feature.json ;
endef
ensemble_files = $(foreach s,$(call seeds_of,$1),$(RUNS)/$1/traces-$2/seed-$s/feature.json)

define study_rules
$(if $($1.recording),,$(call stamp,$(RUNS)/$1/simulate.params,gt=$(call gt_of,$1) scene=$($1.scene) args=$(or $($1.simulate),-n 20 --seed 0)))
$(call stamp,$(RUNS)/$1/ingest.params,recording=$(call recording_of,$1) scene=$($1.scene) args=$($1.ingest))
$(if $($1.rate),$(call stamp,$(RUNS)/$1/rate.params,gt=$(call gt_of,$1)))
$(call stamp,$(RUNS)/$1/testset.params,scene=$($1.scene) n=$(TESTSET_N) seed=$(TESTSET_SEED))
$(call stamp,$(RUNS)/$1/select.params,seeds=$(SELECT_SEEDS) $(if $($1.select),select=$($1.select)) args=$(LEARN_ARGS) \
  ratings=$(call ratings_of,$1))
$(call stamp,$(RUNS)/$1/learn.params,epochs=$(EPOCHS) subspace=$(call subspace_of,$1) $(if $($1.select),select=$($1.select)) \
  args=$(LEARN_ARGS) $($1.learn) ratings=$(call ratings_of,$1))
$(call stamp,$(RUNS)/$1/report.params,gt=$(call gt_of,$1) traces=$(call traces_of,$1) seeds=$(call seeds_of,$1) args=$(EVALUATE_ARGS))

$(RUNS)/$1/simulated.mcap: $($1.scene) $(RUNS)/$1/simulate.params
	$$(LAUNCH) $$(FERLCTL) simulate traces --gt $(call gt_of,$1) $(if $($1.scene),--scene $($1.scene)) \
	  $(or $($1.simulate),-n 20 --seed 0) -o $$@

$(RUNS)/$1/traces.parquet: $(call recording_files,$(call recording_of,$1)) $($1.scene) $(RUNS)/$1/ingest.params
	$$(LAUNCH) $$(FERLCTL) ingest $(call recording_of,$1) $(if $($1.scene),--scene $($1.scene)) $($1.ingest) -o $$@

$(RUNS)/$1/states.parquet: $(RUNS)/$1/traces.parquet
	$$(LAUNCH) $$(FERLCTL) states $$< -o $$@

$(RUNS)/$1/ratings.csv: $(RUNS)/$1/states.parquet $(RUNS)/$1/rate.params
	$$(LAUNCH) $$(FERLCTL) rate $$< --gt $(call gt_of,$1) -o $$@

$(RUNS)/$1/testset.parquet: $($1.scene) $(RUNS)/$1/testset.params
	$$(LAUNCH) $$(FERLCTL) testset $(if $($1.scene),--scene $($1.scene)) -n $(TESTSET_N) --seed $(TESTSET_SEED) -o $$@

# one trace cannot be split for held-out selection: select once on all traces, reuse it
$(RUNS)/$1/subspace.json: $(RUNS)/$1/states.parquet $(RUNS)/$1/select.params $(call ratings_of,$1)
	$$(LAUNCH) $$(FERLCTL) select-subspace $$< --seeds $(SELECT_SEEDS) $(call ratings_arg,$1) $($1.select) $$(threads_arg) -o $$@

$(if $(filter ensemble,$(call grain,$1)),$(foreach n,$(call traces_of,$1),$(eval $(call ensemble_rule,$1,$n))),\
  $(foreach n,$(call traces_of,$1),$(foreach s,$(call seeds_of,$1),$(eval $(call feature_rule,$1,$n,$s)))))

$(RUNS)/$1/report/report.json: $(call features_of,$1) $(RUNS)/$1/testset.parquet $(RUNS)/$1/report.params
	$$(LAUNCH) $$(FERLCTL) evaluate $(patsubst %/feature.json,%,$(call features_of,$1)) \
	  --gt $(call gt_of,$1) --testset $(RUNS)/$1/testset.parquet $(EVALUATE_ARGS) -o $$(@D)

$(RUNS)/$1/subspace-tally.json: $(call features_of,$1) $(SCRIPTS)/subspace_tally.py
	$$(PYTHON) $(SCRIPTS)/subspace_tally.py --study $1 --gt $(call gt_of,$1) -o $$@ \
	  $(call features_of,$1)

.PHONY: $1
$1: $(RUNS)/$1/report/report.json $(RUNS)/$1/subspace-tally.json
endef

$(foreach st,$(STUDIES),$(eval $(call study_rules,$(st))))

# the index lists the studies and their notes: a stamp, so adding a study or a note rebuilds it
$(call stamp,$(RUNS)/index.params,$(foreach st,$(STUDIES),$(st):$(call gt_of,$(st)):$(subst $(space),_,$($(st).note))))

$(RUNS)/index.html: $(report_targets) $(foreach st,$(STUDIES),$(RUNS)/$(st)/subspace-tally.json) \
  $(RUNS)/index.params $(SCRIPTS)/paper_index.py
	$(PYTHON) $(SCRIPTS)/paper_index.py --runs $(RUNS) \
	  $(foreach st,$(STUDIES),--study '$(st)|$(call gt_of,$(st))|$(call recording_of,$(st))|$(call sq,$($(st).note))') \
	  $(foreach link,$(INDEX_LINKS),--link '$(call sq,$(subst _, ,$(link)))') -o $@

# under make -n, a stamp that would change is a forced target; files that add stamps after this one
# (experiments/rewards.mk) end with $(eval $(forced_stamps)) too
define forced_stamps
ifneq ($$(strip $$(_changed_stamps)),)
$$(sort $$(_changed_stamps)): _ferl_force
	@echo "$$@: parameters changed (make -n records nothing)"
_changed_stamps :=
endif
endef
.PHONY: _ferl_force
_ferl_force:
$(eval $(forced_stamps))

.PHONY: features reports prepare list-targets list-prepare
features: $(feature_targets)
reports: $(report_targets)
prepare: $(prepare_targets)
# one target per learn-feature run per line: the units of a job array (prepare them first: scripts/slurm-array.sh)
list-targets:
	@printf '%s\n' $(run_targets)
list-prepare:
	@printf '%s\n' $(prepare_targets)
