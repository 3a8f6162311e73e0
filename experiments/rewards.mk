# The paper's reward comparison (FERL, HRI 2021, Sec. 4, H4/H5) as file targets, included by paper.mk
# after ferl.mk (it uses ferl.mk's stamp, seeds and launcher helpers and its learned features).
#
# Per task t (REWARD_TASKS), under $(RUNS)/rewards/task<t>/:
#   demos.parquet            ferlctl ingest --kind demos   <- task<t>.demos (a recording; empty: simulated)
#   simulated-demos.mcap     ferlctl simulate demos         (tasks without a recording)
#   truth.json               ferlctl reward init            the true reward (coffee 0, known 10, unknown 10)
#   testset.parquet          ferlctl testset                (REWARD_TESTSET_N states, seed REWARD_TESTSET_SEED)
#   pairs.parquet            ferlctl pairs                  (REWARD_PAIRS pairs, EE moving > 0.7 m)
#   ferl/traces-N/seed-S/    ferlctl reward init            coffee + known + the feature study's
#                                                           traces-N/seed-S FEATURE_DIR, weights task<t>.ferl
#   irl/demos-N/             ferlctl irl --seeds            seed-<s>/ REWARD_DIRs (all seeds in one run;
#                                                           one seed: a REWARD_DIR)
#   report/                  ferlctl evaluate-reward        every reward above: MSE vs N, regrets, H4/H5
# and $(RUNS)/rewards/index.html, index.md: one row per task.
#
# FERL's weights are the ones the authors learned from real pushes (task<t>.ferl, their
# FAIRL_cost_gen_test.py); ME-IRL gets the known features coffee + task<t>.known, as theirs.

REWARD_TASKS ?= 1 2 3
REWARD_N ?= 1 2 3 4 5 6 7 8 9 10
REWARD_SEEDS ?= 0-9
IRL_ITERATIONS ?= 50
IRL_ARGS ?=
REWARD_TESTSET_N ?= 10000
REWARD_TESTSET_SEED ?= 0
REWARD_PAIRS ?= 100
REWARD_PAIRS_SEED ?= 0
REWARD_SCENE ?= $(SCENES)/laptop.yaml
REWARD_EVALUATE_ARGS ?=
_examples := $(_paper_dir)../examples

task1.unknown ?= laptop
task1.known ?= table
task1.study ?= laptop
task1.demos ?= $(DATA)/mcap/tablelaptop_case1.mcap
task1.strata ?= $(_examples)/demos/tablelaptop_case1.strata.csv
task1.ferl ?= 4.03901256 5.51417794
task2.unknown ?= table
task2.known ?= laptop
task2.study ?= table
task2.demos ?= $(DATA)/mcap/tablelaptop_case2.mcap
task2.strata ?= $(_examples)/demos/tablelaptop_case2.strata.csv
task2.ferl ?= 4.35964768 4.88110989
task3.unknown ?= proxemics
task3.known ?= table
task3.study ?= proxemics
# no public task-3 demonstrations: simulated ones (a lab with the authors' set: task3.demos, task3.strata
# ?= $(_examples)/demos/tableproxemics_case3.strata.csv; task<t>.ingest: extra ingest options, e.g.
# --segments FILE.csv --topic /joint_states)
task3.demos ?=
task3.strata ?=
task3.simulate ?= -n 20 --seed 0
task3.ferl ?= 3.09983027 5.1572305

_rw = $(RUNS)/rewards
reward_seeds := $(call expand_seeds,$(REWARD_SEEDS))
demos_of = $(or $(task$1.demos),$(_rw)/task$1/simulated-demos.mcap)
ferl_rewards_of = $(foreach n,$(REWARD_N),$(foreach s,$(reward_seeds),$(_rw)/task$1/ferl/traces-$n/seed-$s/REWARD.json))
# one seed: a REWARD_DIR; several: seed-<s>/ REWARD_DIRs (the last one written stands for the run)
irl_reward_file := $(if $(word 2,$(reward_seeds)),seed-$(lastword $(reward_seeds))/REWARD.json,REWARD.json)
irl_rewards_of = $(foreach n,$(REWARD_N),$(_rw)/task$1/irl/demos-$n/$(irl_reward_file))
reward_reports := $(foreach t,$(REWARD_TASKS),$(_rw)/task$t/report/report.json)

# $1 task, $2 N, $3 seed: FERL's reward from the feature study's traces-N/seed-S feature
define ferl_reward_rule
$(_rw)/task$1/ferl/traces-$2/seed-$3/REWARD.json: $(RUNS)/$(task$1.study)/traces-$2/seed-$3/feature.json \
  $(_rw)/task$1/ferl.params
	$$(LAUNCH) $$(FERLCTL) reward init --term coffee=0 --term $(task$1.known)=$(word 1,$(task$1.ferl)) \
	  --term $(RUNS)/$(task$1.study)/traces-$2/seed-$3=$(word 2,$(task$1.ferl)) -o $$@
endef

# $1 task, $2 N: ME-IRL from N demonstrations, every seed side by side in one run
define irl_rule
$(_rw)/task$1/irl/demos-$2/$(irl_reward_file): $(_rw)/task$1/demos.parquet $(REWARD_SCENE) $(task$1.strata) $(_rw)/task$1/irl.params
	$$(LAUNCH) $$(FERLCTL) irl $(_rw)/task$1/demos.parquet --known coffee --known $(task$1.known) \
	  --scene $(REWARD_SCENE) --demos $2 --seeds $(REWARD_SEEDS) --iterations $(IRL_ITERATIONS) \
	  $(if $(task$1.strata),--strata $(task$1.strata)) $(IRL_ARGS) -o $(_rw)/task$1/irl/demos-$2
endef

define task_rules
$(if $(task$1.demos),,$(call stamp,$(_rw)/task$1/simulate.params,scene=$(REWARD_SCENE) args=$(task$1.simulate)))
$(call stamp,$(_rw)/task$1/demos.params,recording=$(call demos_of,$1) args=$(task$1.ingest))
$(call stamp,$(_rw)/task$1/truth.params,known=$(task$1.known) unknown=$(task$1.unknown))
$(call stamp,$(_rw)/task$1/testset.params,scene=$(REWARD_SCENE) n=$(REWARD_TESTSET_N) seed=$(REWARD_TESTSET_SEED))
$(call stamp,$(_rw)/task$1/pairs.params,n=$(REWARD_PAIRS) seed=$(REWARD_PAIRS_SEED))
$(call stamp,$(_rw)/task$1/ferl.params,known=$(task$1.known) study=$(task$1.study) weights=$(task$1.ferl))
$(call stamp,$(_rw)/task$1/irl.params,known=$(task$1.known) seeds=$(REWARD_SEEDS) iterations=$(IRL_ITERATIONS) strata=$(task$1.strata) args=$(IRL_ARGS))
$(call stamp,$(_rw)/task$1/report.params,n=$(REWARD_N) seeds=$(REWARD_SEEDS) args=$(REWARD_EVALUATE_ARGS))

$(_rw)/task$1/simulated-demos.mcap: $(REWARD_SCENE) $(_rw)/task$1/simulate.params
	$$(LAUNCH) $$(FERLCTL) simulate demos --task $1 --scene $(REWARD_SCENE) $(task$1.simulate) -o $$@

$(_rw)/task$1/demos.parquet: $(call recording_files,$(call demos_of,$1)) $(_rw)/task$1/demos.params
	$$(LAUNCH) $$(FERLCTL) ingest $(call demos_of,$1) --kind demos $(task$1.ingest) -o $$@

$(_rw)/task$1/truth.json: $(_rw)/task$1/truth.params
	$$(FERLCTL) reward init --term coffee=0 --term $(task$1.known)=10 --term $(task$1.unknown)=10 -o $$@

$(_rw)/task$1/testset.parquet: $(REWARD_SCENE) $(_rw)/task$1/testset.params
	$$(LAUNCH) $$(FERLCTL) testset --scene $(REWARD_SCENE) -n $(REWARD_TESTSET_N) --seed $(REWARD_TESTSET_SEED) -o $$@

$(_rw)/task$1/pairs.parquet: $(_rw)/task$1/pairs.params
	$$(FERLCTL) pairs -n $(REWARD_PAIRS) --seed $(REWARD_PAIRS_SEED) -o $$@

$(foreach n,$(REWARD_N),$(foreach s,$(reward_seeds),$(eval $(call ferl_reward_rule,$1,$n,$s))))
$(foreach n,$(REWARD_N),$(eval $(call irl_rule,$1,$n)))

$(_rw)/task$1/report/report.json: $(call ferl_rewards_of,$1) $(call irl_rewards_of,$1) $(_rw)/task$1/truth.json \
  $(_rw)/task$1/testset.parquet $(_rw)/task$1/pairs.parquet $(_rw)/task$1/report.params
	$$(LAUNCH) $$(FERLCTL) evaluate-reward $(foreach n,$(REWARD_N),$(_rw)/task$1/ferl/traces-$n) \
	  $(foreach n,$(REWARD_N),$(_rw)/task$1/irl/demos-$n) --gt-reward $(_rw)/task$1/truth.json \
	  --testset $(_rw)/task$1/testset.parquet --pairs $(_rw)/task$1/pairs.parquet --scene $(REWARD_SCENE) \
	  --plane-of $(task$1.unknown) $(REWARD_EVALUATE_ARGS) -o $$(@D)

.PHONY: task$1
task$1: $(_rw)/task$1/report/report.json
endef

$(foreach t,$(REWARD_TASKS),$(eval $(call task_rules,$t)))

$(call stamp,$(_rw)/index.params,$(foreach t,$(REWARD_TASKS),$t:$(task$t.unknown):$(call demos_of,$t)))

$(_rw)/index.html: $(reward_reports) $(_rw)/index.params $(SCRIPTS)/rewards_index.py
	$(PYTHON) $(SCRIPTS)/rewards_index.py --runs $(_rw) \
	  $(foreach t,$(REWARD_TASKS),--task '$t|$(task$t.known)|$(task$t.unknown)|$(call demos_of,$t)') -o $@

.PHONY: reward-reports list-reward-targets
reward-reports: $(reward_reports)
# the per-run targets of the reward study (after the feature study's), one per line
list-reward-targets:
	@printf '%s\n' $(foreach t,$(REWARD_TASKS),$(call irl_rewards_of,$t) $(call ferl_rewards_of,$t))

$(eval $(forced_stamps))
