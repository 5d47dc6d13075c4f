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
mjnav run quickstart --quiet && copy quickstart quickstart
mjnav run sim2grid --quiet && copy sim2grid sim2grid
mjnav run paper_fig2_abstraction $R --episodes 200 && copy paper_fig2_abstraction paper_fig2_abstraction
mjnav run paper_fig3_generalization $R --episodes 300 --out runs/paper_fig2_abstraction \
  && copy paper_fig2_abstraction paper_fig3_generalization
mjnav run paper_fig4_relations $S --total-steps 40000 --episodes 200 && copy paper_fig4_relations paper_fig4_relations
mjnav run paper_fig5_comm $S --total-steps 40000 --episodes 200 && copy paper_fig5_comm paper_fig5_comm
# Issue 4's learning target, on the paper's setting (15×15, density 0.15, 2 agents, 7×7
# view, 1024 steps, MLP abstractor, 6-bit messages, lr 1e-4), for the time we had.
mjnav train paper_fig2_abstraction --variant mlp --total-steps 60000 --quiet \
  --out runs/learning_target/mlp/seed_0
mjnav eval --run runs/learning_target/mlp/seed_0 --density 0.25 --episodes 30 \
  --json runs/learning_target/mlp/seed_0/eval/density_0.25.json
mjnav report runs/learning_target --title "Learning target: the paper's setting"
copy learning_target learning_target
