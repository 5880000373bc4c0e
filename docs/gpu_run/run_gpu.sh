#!/usr/bin/env bash
# GPU machine runs: install the carried cp312 wheels; evaluate the baselines on 200 val
# episodes with 16 workers; try a short paper-preset training (process collectors, CUDA
# updates) and evaluate its checkpoint.
set -u
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 PYTHONPATH=/tmp/pylib
# Workers build their worlds before the first weight sync; torchrl's 60-120 s default is short.
export TORCHRL_WEIGHT_SYNC_TIMEOUT=900 WEIGHT_SYNC_TIMEOUT=900
REPO=$PWD
python -m pip install -q --no-index --no-deps --target /tmp/pylib .device/wheels/*.whl 2>&1 | tail -2
cd /tmp   # the checkout's navfusion/ (no compiled core) must not shadow the installed one
python -c "import torch, navfusion._fusion, embreex, torchrl, skfmm; print('torch', torch.__version__, 'cuda', torch.cuda.is_available(), 'cpus', __import__('os').cpu_count())"
t0=$(date +%s)
for a in corners fixed2d fbe fbe+fixed2d random; do
  left=$(( ${EVAL_S:-250} - $(date +%s) + t0 )); [ $left -lt 10 ] && break
  timeout $left python -m navfusion.evaluation.run agent=$a episodes=200 sim.episodes_per_house=10 workers=16 \
    progress=false out=$OUT/eval_${a/+/_} 2>&1 | grep -E "^\| \*\*all|steps in" 
done
[ -n "${SCALING:-}" ] && timeout ${SCALING_S:-150} python $REPO/benchmarks/bench_collect.py --scaling $SCALING 2>&1 | grep -vE "Warning|warn" | tail -12
timeout ${TRAIN_S:-170} python -m navfusion.rl.train preset=paper env=full env.num_worlds=${NW:-4} collector=process \
  collector.num_collectors=${NC:-6} collector.decisions_per_batch=${DPB:-96} \
  collector.total_frames=${FRAMES:-200000} checkpoint.every=1 eval.every=0 device=cuda \
  output_dir=$OUT/train 2>&1 | tr '\r' '\n' | grep -v "^\s*$" | grep -vE "^\s+(File|\^|return|raise)" | tail -25
ls $OUT/train
[ -f $OUT/train/checkpoint.pt ] && timeout 90 python -m navfusion.evaluation.run agent=learned \
  checkpoint=$OUT/train/checkpoint.pt episodes=100 sim.episodes_per_house=10 workers=16 progress=false \
  out=$OUT/learned 2>&1 | grep -E "^\| \*\*all|steps in"
cd $OUT && tar czf results.tgz --exclude='*.tgz' --exclude='checkpoint.pt' * && ls -la
