#!/usr/bin/env bash
# The runs behind results/: every scenario, in order, on this machine's 2 cores
# (see results/README.md). Rerunning skips what is done.
set -euo pipefail
cd "$(dirname "$0")/.."
copy() {  # copy a run's report and plots (not checkpoints or videos) into results/
  mkdir -p "results/$2/plots"
  cp "runs/$1/report.md" "results/$2/report.md"
  cp runs/"$1"/plots/*.png "results/$2/plots/" 2>/dev/null || true
}
# The long figures are made over several resumed runs on machines whose runs/ does not
# last from one run to the next, so their runs are kept in git too: `keep NAME` copies
# runs/NAME (configs, curves, checkpoints, evaluations; not tensorboard logs, videos or
# plots) to results/NAME/runs/, and `restore NAME` copies that back into runs/NAME
# without overwriting anything there, before `mjnav run` resumes it. A finished run
# (train_done.json) keeps its weights alone, policy.pt: its checkpoint.pt there is removed
# (one left from a keep before it finished), or turned into policy.pt by
# `mjnav export-policy`, which checks it bit for bit. An unfinished run keeps checkpoint.pt.
keep() {
  mkdir -p "results/$1/runs"
  tar -C "runs/$1" --exclude=./videos --exclude=./plots --exclude=./report.md \
    --exclude='*/tb' --exclude='.*.tmp' --exclude='*.partial' -cf - . | tar -C "results/$1/runs" -xf -
  local run
  for run in "results/$1"/runs/*/seed_*; do
    if [ -f "$run/train_done.json" ] && [ -f "$run/checkpoint.pt" ]; then
      if [ -f "$run/policy.pt" ]; then rm "$run/checkpoint.pt"
      else mjnav export-policy "$run" --remove-checkpoint; fi
    fi
  done
}
restore() {
  if [ -d "results/$1/runs" ]; then mkdir -p "runs/$1" && cp -rn "results/$1/runs/." "runs/$1/"; fi
}
# The quickstart (1,000,000 decision steps, a 20-minute cap) with its video and its
# run (weights alone), and the learning target on the paper's setting and pipeline
# (30 minutes of training).
mjnav run quickstart --quiet && copy quickstart quickstart && keep quickstart \
  && mkdir -p results/quickstart/videos && cp runs/quickstart/videos/*.mp4 results/quickstart/videos/
mjnav run learning_target --quiet && copy learning_target learning_target
# The side-by-side on the same budget (its mlp variant is learning_target's configuration).
mjnav run learning_compare --quiet && copy learning_compare learning_compare
mjnav run learning_target --set policy.encoder=flat --set policy.abstractor=none \
  --set train.minutes=10 --set train.eval_every=2000000 --out runs/learning_target_flat --quiet \
  && copy learning_target_flat learning_target_flat
# 30 minutes a run against the 8M plateau, the flat encoder under PPO and A3C.
mjnav run plateau_30min --quiet && copy plateau_30min plateau_30min
# Sim-to-grid transfer along a sweep of camera realism (the quickstart's
# recipe; about 16 minutes), then the same policy fine-tuned in MuJoCo (about 10).
mjnav run sim2grid --quiet && copy sim2grid sim2grid
mjnav run sim2grid_finetune --quiet && copy sim2grid_finetune sim2grid_finetune
# The same fine-tune for 15 minutes, and for 4 minutes at the default level 1.
mjnav run sim2grid_finetune --set train.minutes=15 \
  --set 'scenario.description="The sim2grid policy fine-tuned for 15 minutes in MuJoCo under the realistic preset at level 4, evaluated on the grid and at levels 1, 4 and 5."' \
  --out runs/sim2grid_finetune_15min --quiet \
  && copy sim2grid_finetune_15min sim2grid_finetune_15min
mjnav run sim2grid_finetune --set 'scenario.physics={ preset = "realistic", preset_level = 1.0 }' \
  --set 'scenario.description="The sim2grid policy fine-tuned for 4 minutes in MuJoCo under the realistic preset at level 1, evaluated on the grid and at levels 1, 4 and 5."' \
  --out runs/sim2grid_finetune_level1 --quiet && copy sim2grid_finetune_level1 sim2grid_finetune_level1
# The paper's figures at the paper's setting (15×15, density 0.15, 2 robots,
# 7×7 view, 1024 steps), 3 seeds per variant, 2M decision steps per run on learning_target's
# recipe (scenarios/paper_fig2_abstraction.toml says why). On 2 cores (measured): Fig. 2
# about 75 min per seed (4 h), Fig. 3 38 min (it only evaluates Fig. 2's policies), Fig. 4
# about 35 min per seed; Fig. 5 about 80–90 min per seed (seed 0: training 84 min, partly
# beside other jobs; seeds 1 and 2, quiet: 76 and 79 min; evaluations 8 min). `--eval-workers 2`
# plays a seed's evaluations in two processes (the same numbers as one). Every command
# resumes what an earlier run left unfinished; to commit a figure part-way,
# `mjnav report runs/<name>` and copy it.
mjnav run paper_fig2_abstraction --eval-workers 2 --quiet && copy paper_fig2_abstraction paper_fig2_abstraction
mjnav run paper_fig3_generalization --eval-workers 2 --quiet && copy paper_fig3_generalization paper_fig3_generalization
mjnav run paper_fig4_relations --eval-workers 2 --quiet && copy paper_fig4_relations paper_fig4_relations
# Fig. 4's remote4 without abstraction (1 seed, about 15 min): relations or abstractor?
mjnav run paper_fig4_diagnosis --eval-workers 2 --quiet && copy paper_fig4_diagnosis paper_fig4_diagnosis
mjnav run paper_fig5_comm --eval-workers 2 --quiet && copy paper_fig5_comm paper_fig5_comm
# A positive control for the channel (about 25 min): a task where a robot on the goal
# could name its cell to its partner; does the pipeline learn to signal?
mjnav run comm_control --eval-workers 2 --quiet && copy comm_control comm_control
# The same without the message entropy bonus (seed 0, about 13 min).
mjnav run comm_control --seeds 1 --set train.message_entropy_coef=0.0 \
  --set 'scenario.description="comm_control with no message entropy bonus (message_entropy_coef 0, against 0.01): seed 0."' \
  --eval-workers 2 --quiet --out runs/comm_control_msgent0 && copy comm_control_msgent0 comm_control_msgent0
# The same with the torso input normalised per feature (PolicyConfig.input_norm, which
# lets the pipeline learn the one-step game of `mjnav bench signal`; about 14 min).
mjnav run comm_control --set policy.input_norm=true \
  --set 'scenario.description="comm_control with the torso input normalised (policy.input_norm = true): 0 vs 6 message bits, 2 seeds."' \
  --eval-workers 2 --quiet --out runs/comm_control_norm && copy comm_control_norm comm_control_norm
# The same control with the goal in one of the room's four corners (env.goal_cells), with
# input_norm: with the message entropy bonus, without it, and without it with every
# message lost (env.drop_prob = 1), 2 seeds each, about 9 min a command.
mjnav run comm_control_corners --set policy.input_norm=true \
  --set 'scenario.description="comm_control_corners with the torso input normalised (policy.input_norm = true): 0 vs 6 message bits, 2 seeds."' \
  --eval-workers 2 --quiet --out runs/comm_control_corners_norm && copy comm_control_corners_norm comm_control_corners_norm
mjnav run comm_control_corners --set policy.input_norm=true --set train.message_entropy_coef=0.0 \
  --set 'scenario.description="comm_control_corners with the torso input normalised (policy.input_norm = true) and no message entropy bonus (train.message_entropy_coef = 0): 0 vs 6 message bits, 2 seeds."' \
  --eval-workers 2 --quiet --out runs/comm_control_corners_norm_msgent0 && copy comm_control_corners_norm_msgent0 comm_control_corners_norm_msgent0
mjnav run comm_control_corners --set policy.input_norm=true --set train.message_entropy_coef=0.0 --set env.drop_prob=1.0 \
  --set 'scenario.description="comm_control_corners_norm_msgent0 with every message lost in training and test (env.drop_prob = 1): the message head trains, nothing arrives; 2 seeds."' \
  --eval-workers 2 --quiet --out runs/comm_control_corners_dropped && copy comm_control_corners_dropped comm_control_corners_dropped
# The same (input_norm, no message entropy bonus) with the signalling bonus, then with the
# listening bonus too (Eccles et al. 2019; train.signalling_coef, train.listening_coef).
mjnav run comm_control_corners --set policy.input_norm=true --set train.message_entropy_coef=0.0 --set train.signalling_coef=0.05 \
  --set 'scenario.description="comm_control_corners with the torso input normalised (policy.input_norm = true), no message entropy bonus and a signalling bonus (train.signalling_coef = 0.05): 0 vs 6 message bits, 2 seeds."' \
  --eval-workers 2 --quiet --out runs/comm_control_corners_signalling && copy comm_control_corners_signalling comm_control_corners_signalling
mjnav run comm_control_corners --set policy.input_norm=true --set train.message_entropy_coef=0.0 --set train.signalling_coef=0.05 --set train.listening_coef=0.1 \
  --set 'scenario.description="comm_control_corners with the torso input normalised (policy.input_norm = true), no message entropy bonus, a signalling bonus (train.signalling_coef = 0.05) and a listening bonus (train.listening_coef = 0.1): 0 vs 6 message bits, 2 seeds."' \
  --eval-workers 2 --quiet --out runs/comm_control_corners_listening && copy comm_control_corners_listening comm_control_corners_listening
# The signalling run on 8M steps a run (seed 0, about 25 min).
mjnav run comm_control_corners --seeds 1 --set policy.input_norm=true --set train.message_entropy_coef=0.0 --set train.signalling_coef=0.05 \
  --set train.total_steps=8000000 --set train.eval_every=1000000 \
  --set 'scenario.description="comm_control_corners_signalling on 8M decision steps a run (train.total_steps = 8000000): seed 0."' \
  --eval-workers 2 --quiet --out runs/comm_control_corners_signalling_8m && copy comm_control_corners_signalling_8m comm_control_corners_signalling_8m
# The communication track: only robot 0 sees and is told the goal; 0 vs 6 bits beside a
# listener told the goal, 5 seeds x 30 minutes a run. Its horizon (max_steps_factor) is
# calibrated with the planner references, training nothing (results/comm_track/calibration.md):
#   python results/comm_track/calibrate.py comm_goal --factors 2 3 4 6
mjnav run comm_goal --eval-workers 2 --quiet && copy comm_goal comm_goal
mjnav run comm_goal_3 --eval-workers 2 --quiet && copy comm_goal_3 comm_goal_3
# How far 2M is from the plateau: Fig. 2's none at 4M and 8M steps, flat at 4M / 8M / 16M,
# mlp at 4M (seed 0; training 1,244 + 2,413 s for none, 324 + 491 + 945 s for flat).
mjnav run paper_budget --eval-workers 2 --quiet && copy paper_budget paper_budget
# The same in a smaller world: 9×9, 128-step episodes, none at 1M / 2M / 4M (about 40 min).
mjnav run paper_budget_9x9 --eval-workers 2 --quiet && copy paper_budget_9x9 paper_budget_9x9
# Fig. 2 on 8M steps a run, where its best variant's curve has flattened (paper_budget):
# 8.2 h of training for seed 0 (mlp 8,270 s, none 6,599, rgae 12,958, flat 1,535; mlp seed 1
# 11,646 s on a slower machine), made over several resumed runs (restore / keep above).
for name in paper_fig2_abstraction_8m paper_fig3_generalization_8m paper_fig4_relations_8m \
  paper_fig5_comm_8m; do
  # Figs. 3, 4 and 5 on the same 8M budget (Fig. 3 and Fig. 4's all14 on Fig. 2's 8M
  # policies): 32 min (Fig. 3, evaluation only); Fig. 4's local8 and remote4
  # train faster than all14 (seeds 0 / 1: local8 5,625 / 4,677 s, remote4
  # 6,233 / 5,842 s of training), Fig. 5's four MLP runs a seed took 4,548-9,221 s each
  # (22.8 h for its twelve): about 3.3 h (Fig. 4) and 6-9 h (Fig. 5) of
  # training a seed. Each run keeps what it made, finished or not.
  restore "$name"
  status=0
  mjnav run "$name" --eval-workers 2 --quiet || status=$?
  keep "$name"
  [ "$status" -eq 0 ] && copy "$name" "$name"
  [ "$status" -eq 0 ] || exit "$status"
done
# Bringing kept runs up to a changed evaluation, e.g. the shuffle intervention
# (learners/evaluation/batch.py, ChannelIntervention: never an episode's own messages) or
# the bootstrap (one generator per comparison, 10,000 draws, seeds paired by number):
# delete their shuffled evaluations and run the figure again, which redoes
# only what is missing and rewrites the report (OMP_NUM_THREADS=1 when a training job
# shares the cores):
#   rm runs/paper_fig2_abstraction_8m/*/seed_*/eval/density_0.15_shuffle.json
#   mjnav run paper_fig2_abstraction_8m --eval-workers 1 --quiet   # and paper_fig4_relations_8m
#   mjnav report runs/paper_fig3_generalization_8m                 # verdicts only
# and the same for comm_control_corners_listening (room_shuffle.json, its command above).
# The channel probes (with the episode-block permutation null,
# learners.evaluation.stats.block_permutation_null) are redone the same way, by moving
# their analysis/probes.json aside and running again:
#   for f in runs/paper_fig2_abstraction_8m/*/seed_*/analysis/probes.json; do mv "$f" "$f.old"; done
#   mjnav run paper_fig2_abstraction_8m --eval-workers 1 --quiet --out runs/paper_fig2_abstraction_8m
# (OMP_NUM_THREADS=1 beside training), the same for paper_fig4_relations_8m, and
# comm_control_corners_listening with its command above (--eval-workers 1 --out
# runs/comm_control_corners_listening). scenario.json now keeps every
# distinct command a run has seen ("commands"); the report names the first.
