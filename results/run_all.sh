#!/usr/bin/env bash
# The reduced runs behind results/: every scenario, in order, on this machine's 2 cores.
# Reduced: 9×9 mazes (128-step episodes) instead of 15×15 (1024), 100k training steps
# per run (40k for Fig. 4 and 5, for want of time), lr 1e-3 instead of the paper's
# 1e-4, one seed; see results/README.md. Rerunning skips what is done.
set -euo pipefail
cd "$(dirname "$0")/.."
S="--set env.size=9 --set env.max_steps=128 --set train.lr=0.001 --quiet"
R="$S --total-steps 100000"
copy() {  # copy a run's report and plots (not checkpoints or videos) into results/
  mkdir -p "results/$2/plots"
  cp "runs/$1/report.md" "results/$2/report.md"
  cp runs/"$1"/plots/*.png "results/$2/plots/" 2>/dev/null || true
}
# Issue 9: the quickstart (2.5 minutes of training) with its video, and the learning
# target on the paper's setting and pipeline (30 minutes of training).
mjnav run quickstart --quiet && copy quickstart quickstart \
  && mkdir -p results/quickstart/videos && cp runs/quickstart/videos/*.mp4 results/quickstart/videos/
mjnav run learning_target --quiet && copy learning_target learning_target
# The side-by-side on the same budget (its mlp variant is learning_target's configuration).
mjnav run learning_compare --quiet && copy learning_compare learning_compare
mjnav run learning_target --set policy.encoder=flat --set policy.abstractor=none \
  --set train.minutes=10 --set train.eval_every=2000000 --out runs/learning_target_flat --quiet \
  && copy learning_target_flat learning_target_flat
# Issue 11: sim-to-grid transfer along a sweep of camera realism (the quickstart's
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
# The reduced runs of issue 4 (before the learning recipe of issue 9).
mjnav run paper_fig2_abstraction $R --episodes 200 && copy paper_fig2_abstraction paper_fig2_abstraction
mjnav run paper_fig3_generalization $R --episodes 300 --out runs/paper_fig2_abstraction \
  && copy paper_fig2_abstraction paper_fig3_generalization
mjnav run paper_fig4_relations $S --total-steps 40000 --episodes 200 && copy paper_fig4_relations paper_fig4_relations
mjnav run paper_fig5_comm $S --total-steps 40000 --episodes 200 && copy paper_fig5_comm paper_fig5_comm
