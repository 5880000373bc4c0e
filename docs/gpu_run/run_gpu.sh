#!/usr/bin/env bash
# The GPU machine run (16 vCPUs + one H100), in calls of at most 10 minutes each:
#   PHASE=1  install the carried cp312 wheels (.device/wheels: navfusion + its pure-Python and
#            cp312 dependencies, see benchmarks/README.md); one-core agent speed; collection
#            scaling 1 -> 16 workers; then paper-preset training (15 collector processes x 2
#            worlds, the policy on CUDA in the workers, PPO updates on CUDA) until the call's
#            time is up — killed, it leaves its last checkpoint in /tmp/train.
#   PHASE=2  resume that run (resume=...) for TRAIN_S seconds, then evaluate the checkpoint and
#            the corners+fixed3d baseline on the same 200 val episodes.
#   PHASE=3  speed only: the bare agent on 1 and 16 processes (with its stages), collection
#            scaling 1 -> 16, training throughput for ASYNC_S seconds with asynchronous
#            collection (collector.sync=false, ASYNC_DPB decisions per worker batch), then SYNC_S seconds (0: skip) with
#            synchronous collection; metrics_async.csv and metrics_sync.csv land in $OUT.
#   PHASE=4  where the workers' policy should run: collection at paper sizes (4,096 points,
#            240^2 map, 2 worlds per worker) on NC workers (default 15) with the policy on the
#            CPU and then on CUDA (collect_cpu.txt, collect_cuda.txt; POLICY_S seconds each).
#   PHASE=5  PHASE=3's speed measurements without training (the bare agent and collection
#            scaling, synchronous and asynchronous), then PHASE=4.
#   PHASE=9  PHASE=8's peer scaling, collection scaling 1 -> 16 with the workers' policy on CUDA
#            (collect_scaling_cuda.txt), then two asynchronous trainings (TRAIN9_S seconds each; DPB_A/MB_A
#            and DPB_B/MB_B decisions per batch / minibatch) with worker 0 profiled
#            (navfusion.rl.profiling: prof_A/worker0.prof, prof_B/worker0.prof) and the update's parts
#            in metrics_A.csv / metrics_B.csv.
#   PHASE=10 collection scaling 1 -> 16 at paper sizes with the workers' policy on CUDA
#            (collect_scaling_paper_cuda.txt), then PHASE=9's training B for TRAIN10_S seconds.
#   PHASE=11 paper-size collection on 16 workers with 2 and 4 worlds each (collect_w2.txt,
#            collect_w4.txt), then training B with the faster count for TRAIN11_S seconds.
#   PHASE=12 PHASE=11's 2-world collection with an older wheel (.device/old) and the current
#            one, ABBA (collect_ab.txt).
#   PHASE=13 one core at paper sizes with the policy on CUDA: direct and 1-worker process
#            collectors against the plain loop (collect_vs_peer_paper_cuda.txt).
#   PHASE=16 training B for TRAIN16_S seconds, then the learned agent on the 200 val episodes.
#   PHASE=15 training B for TRAIN15_S seconds (no profiling), then PHASE=12 (AB15=0: skip).
#   PHASE=14 PHASE=13, then training B for TRAIN14_S seconds (worker 0 profiled with PROF14=1).
#   PHASE=8  agent_scaling.py --peer (the collector's peer) on 1 and 16 processes, then
#            PHASE=7's asynchronous training (metrics_async.csv, train_log.txt).
#   PHASE=7  the pipe capacity, PHASE=6's traced scaling, asynchronous paper-preset training
#            for ASYNC_S seconds (metrics_async.csv), PHASE=4 (NC workers), then PHASE=6's
#            paper-size one-core comparison.
#   PHASE=6  collection scaling 1 -> 16 workers, asynchronous, with each worker's start-up
#            traced (NAVFUSION_TRACE_STARTUP=1: startup_trace.txt), then the one-core
#            comparison of the direct collector with the plain agent loop at paper sizes
#            (collect_vs_peer_paper.txt).
# Results land in $OUT (the device tool's output folder; at 19:41 its ninth file did not come back,
# "(count)": keep to eight). With
# NAVFUSION_TRACE_STARTUP=1 the trainer also prints how long each worker's Process.start() took
# (long starts: workers started one at a time; see navfusion/rl/collect.py).
# Before (on the development machine; .device/ is not in git): the cp312 wheels, ~20 MB,
#   python3.12 -m pip wheel --no-deps -w .device/wheels .            # navfusion, from this tree
#   python3.12 -m pip download --no-deps --only-binary=:all: --python-version 3.12 -d .device/wheels \
#     torchrl==0.14.1 tensordict==0.14.3 embreex trimesh hydra-core omegaconf antlr4-python3-runtime==4.9.3 \
#     tqdm cloudpickle importlib_metadata packaging pyvers
#   python3.12 -m pip wheel --no-deps -w .device/wheels scikit-fmm   # no wheel on PyPI
# and carry .device/wheels with the call.
set -u
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 PYTHONPATH=/tmp/pylib
# Workers build their worlds before the first weight sync; torchrl's 60-120 s default is short.
export TORCHRL_WEIGHT_SYNC_TIMEOUT=900 WEIGHT_SYNC_TIMEOUT=900
REPO=$PWD
[ -d /tmp/pylib/navfusion ] || python -m pip install -q --no-index --no-deps --target /tmp/pylib .device/wheels/*.whl 2>&1 | tail -2
cd /tmp   # the checkout's navfusion/ (no compiled core) must not shadow the installed one
python -c "import torch, navfusion._fusion, navfusion._render, navfusion._fmm, torchrl; print('torch', torch.__version__, 'cuda', torch.cuda.is_available(), 'cpus', __import__('os').cpu_count())"

TRAIN=(preset=paper env=full env.num_worlds=2 collector=process collector.num_collectors=${NC:-15}
       collector.decisions_per_batch=${DPB:-240} collector.policy_device=${POLICY_DEVICE:-cuda}
       collector.total_frames=${FRAMES:-2000000} checkpoint.every=2 eval.every=0 eval.episodes=0 device=cuda
       output_dir=/tmp/train)
train() {  # $1: seconds
  timeout "$1" python -m navfusion.rl.train "${TRAIN[@]}" "${@:2}" 2>&1 | tr '\r' '\n' | grep -v "^\s*$" \
    | grep -vE "Warning|warn\(|^\s+(File|\^|return|raise)" | tee -a $OUT/train_log.txt | tail -8
  cp /tmp/train/metrics.csv $OUT/metrics.csv 2>/dev/null
}

speed() {  # the bare agent and collection scaling (laptop sizes), 1 -> 16 processes
  lscpu | grep -E "^(Model name|Thread|Core|Socket|CPU\(s\)|L3)" | tee $OUT/lscpu.txt
  timeout ${AGENT_S:-100} python $REPO/benchmarks/agent_scaling.py --workers ${AGENT_K:-1,16} --episodes 3 | tee $OUT/agent_scaling.txt
  # SCALING_S must cover the 16 workers' start-up (~140 s there) and both runs: 110 s did not.
  for mode in ${SCALING_MODES:-sync async}; do  # async: each worker's batch as soon as it is ready
    flag=""; [ $mode = async ] && flag=--async
    timeout ${SCALING_S:-330} python $REPO/benchmarks/bench_collect.py --scaling ${SCALING:-1,16} --frames ${SCALING_FRAMES:-2400} $flag 2>&1 \
      | grep -vE "Warning|warn\(" | tail -4 | tee $OUT/collect_scaling_$mode.txt
  done
}
policy_devices() {  # paper-size collection on NC workers x 2 worlds, the workers' policy on the CPU, then CUDA
  [ "${POLICY_S:-200}" = 0 ] && return
  for dev in cpu cuda; do
    timeout ${POLICY_S:-200} python $REPO/benchmarks/bench_collect.py --scaling ${NC:-15} --frames ${POLICY_FRAMES:-3000} --points 4096 \
      --map-size 240 --worlds 2 --policy-device $dev 2>&1 | grep -vE "Warning|warn\(" | tail -3 | tee $OUT/collect_$dev.txt
  done
}

pipe_check() {  # the capacity of a fresh pipe: under ~40 KB, spawned workers used to start one at a time
  python -c "import fcntl, os; r, w = os.pipe(); print('pipe capacity', fcntl.fcntl(w, 1032), 'B')" | tee $OUT/pipe.txt
}
traced_scaling() {  # collection scaling, asynchronous, each worker's start-up traced
  NAVFUSION_TRACE_STARTUP=1 timeout ${SCALING_S:-330} python $REPO/benchmarks/bench_collect.py --scaling ${SCALING:-1,16} \
    --frames ${SCALING_FRAMES:-2400} --async 2>&1 | grep -vE "Warning|warn\(" > $OUT/startup_trace.txt
  grep -E "^k=" $OUT/startup_trace.txt | tee $OUT/collect_scaling_async.txt
}
if [ "${PHASE:-1}" = 16 ]; then
  # Training B for TRAIN16_S seconds from scratch (no profiling), its checkpoint into $OUT, then
  # the learned agent on the 200 val episodes of the results table (eval_summary.md,
  # eval_summary.json, eval_episodes.jsonl). The baseline's row on those episodes is
  # fixed3d_summary.md (identical here and on the development VM).
  : ${DPB_B:=120} ${MB_B:=64}
  lscpu | grep -E "^(Model name|L3|CPU\(s\)|Thread)" | tee $OUT/lscpu.txt
  rm -rf /tmp/train /tmp/eval_learned
  train ${TRAIN16_S:-200} collector.sync=false collector.decisions_per_batch=$DPB_B ppo.minibatch_size=$MB_B
  mv $OUT/metrics.csv $OUT/metrics_B.csv 2>/dev/null
  cp /tmp/train/checkpoint.pt $OUT/ 2>/dev/null
  timeout ${EVAL_S:-150} python -m navfusion.evaluation.run agent=learned checkpoint=/tmp/train/checkpoint.pt episodes=200 \
    sim.episodes_per_house=10 workers=16 progress=false out=/tmp/eval_learned 2>&1 | grep -E "^\| \*\*all|steps in|Error"
  for f in summary.md summary.json episodes.jsonl; do cp /tmp/eval_learned/$f $OUT/eval_$f 2>/dev/null; done
elif [ "${PHASE:-1}" = 15 ]; then
  # Training B for TRAIN15_S seconds (no profiling), then PHASE=12's ABBA collection.
  : ${DPB_B:=120} ${MB_B:=64}
  lscpu | grep -E "^(Model name|L3|CPU\(s\)|Thread)" | tee $OUT/lscpu.txt
  rm -rf /tmp/train
  train ${TRAIN15_S:-330} collector.sync=false collector.decisions_per_batch=$DPB_B ppo.minibatch_size=$MB_B
  mv $OUT/metrics.csv $OUT/metrics_B.csv 2>/dev/null
  [ "${AB15:-1}" = 1 ] && (cd $REPO && PHASE=12 bash docs/gpu_run/run_gpu.sh)
elif [ "${PHASE:-1}" = 14 ]; then
  # PHASE=13's one-core comparison (COMPARE14_S seconds; 0: skip), then the asynchronous
  # paper-preset training (NC workers x 2 worlds, DPB_B decisions a batch, minibatch MB_B) for
  # TRAIN14_S seconds, worker 0 profiled when PROF14=1 (prof_B/worker0.prof).
  : ${DPB_B:=120} ${MB_B:=64}
  lscpu | grep -E "^(Model name|L3|CPU\(s\)|Thread)" | tee $OUT/lscpu.txt
  [ "${COMPARE14_S:-130}" != 0 ] && timeout ${COMPARE14_S:-130} python $REPO/benchmarks/bench_collect.py --points 4096 --map-size 240 \
    --split train --process --policy-device cuda --frames ${COMPARE_FRAMES:-1500} 2>&1 | grep -vE "Warning|warn\(" | tail -4 \
    | tee $OUT/collect_vs_peer_paper_cuda.txt
  rm -rf /tmp/train
  prof=""; [ "${PROF14:-0}" = 1 ] && prof=$OUT/prof_B
  NAVFUSION_PROFILE_WORKERS=$prof train ${TRAIN14_S:-300} collector.sync=false \
    collector.decisions_per_batch=$DPB_B ppo.minibatch_size=$MB_B
  mv $OUT/metrics.csv $OUT/metrics_B.csv 2>/dev/null
elif [ "${PHASE:-1}" = 13 ]; then
  # One core at paper sizes with the policy on CUDA: the direct collector and a 1-worker
  # process collector against the plain agent loop (collect_vs_peer_paper_cuda.txt).
  lscpu | grep -E "^(Model name|L3)" | tee $OUT/lscpu.txt
  timeout ${COMPARE13_S:-150} python $REPO/benchmarks/bench_collect.py --points 4096 --map-size 240 --split train \
    --process --policy-device cuda --frames ${COMPARE_FRAMES:-1500} 2>&1 | grep -vE "Warning|warn\(" | tail -4 \
    | tee $OUT/collect_vs_peer_paper_cuda.txt
elif [ "${PHASE:-1}" = 12 ]; then
  # The same paper-size collection (16 workers x 2 worlds, policy on CUDA) with an older
  # navfusion wheel (.device/old, installed over the current one in /tmp/pylib_old) and the
  # current one, in ABBA order on one machine: old, new, new, old (collect_ab.txt).
  [ -d /tmp/pylib_old/navfusion ] || python -m pip install -q --no-index --no-deps --target /tmp/pylib_old $REPO/.device/old/*.whl 2>&1 | tail -2
  lscpu | grep -E "^(Model name|L3)" | tee $OUT/lscpu.txt
  for v in old new new old; do
    pp=/tmp/pylib; [ $v = old ] && pp=/tmp/pylib_old:/tmp/pylib
    echo -n "$v " | tee -a $OUT/collect_ab.txt
    script=$REPO/benchmarks/bench_collect.py  # the old wheel's own benchmark script when carried with it
    [ $v = old ] && [ -f $REPO/.device/old/bench_collect.py ] && script=$REPO/.device/old/bench_collect.py
    PYTHONPATH=$pp timeout ${COLLECT12_S:-100} python $script --scaling 16 --frames ${SCALING_FRAMES:-2000} \
      --async --policy-device cuda --points 4096 --map-size 240 --worlds 2 2>&1 | grep -E "^k=" | tee -a $OUT/collect_ab.txt
  done
elif [ "${PHASE:-1}" = 11 ]; then
  # Paper-size collection on 16 workers with 2 and then 4 worlds each (policy on CUDA), then
  # an asynchronous paper-preset training of TRAIN11_S seconds with the faster count (NW), with
  # worker 0 profiled.
  : ${DPB_B:=120} ${MB_B:=64}
  lscpu | grep -E "^(Model name|L3)" | tee $OUT/lscpu.txt
  best=0; NW=2
  for nw in ${WORLDS11:-2 4}; do
    timeout ${COLLECT11_S:-110} python $REPO/benchmarks/bench_collect.py --scaling 16 --frames ${SCALING_FRAMES:-3000} \
      --async --policy-device cuda --points 4096 --map-size 240 --worlds $nw 2>&1 | grep -E "^k=" | tee $OUT/collect_w$nw.txt
    rate=$(awk '/^k=/{print int($3)}' $OUT/collect_w$nw.txt); rate=${rate:-0}
    [ "$rate" -gt "$best" ] && best=$rate && NW=$nw
  done
  echo "training with $NW worlds per worker" | tee -a $OUT/train_log.txt
  rm -rf /tmp/train
  TRAIN=("${TRAIN[@]/env.num_worlds=2/env.num_worlds=$NW}")
  NAVFUSION_PROFILE_WORKERS=$OUT/prof_B train ${TRAIN11_S:-200} collector.sync=false \
    collector.decisions_per_batch=$(( DPB_B * NW / 2 )) ppo.minibatch_size=$MB_B
  mv $OUT/metrics.csv $OUT/metrics_B.csv 2>/dev/null
elif [ "${PHASE:-1}" = 10 ]; then
  # Paper-size collection scaling (4,096 points, 240^2 map, 2 worlds per worker) on 1 and 16
  # workers with the policy on CUDA, then one asynchronous paper-preset training of TRAIN10_S
  # seconds (decisions_per_batch DPB_B, minibatch MB_B) with worker 0 profiled.
  : ${DPB_B:=120} ${MB_B:=64}
  lscpu | grep -E "^(Model name|L3)" | tee $OUT/lscpu.txt
  [ "${CUDA_SCALING_S:-150}" != 0 ] && NAVFUSION_TRACE_STARTUP=1 timeout ${CUDA_SCALING_S:-150} python $REPO/benchmarks/bench_collect.py \
    --scaling 1,16 --frames ${SCALING_FRAMES:-3000} --async --policy-device cuda --points 4096 --map-size 240 --worlds 2 2>&1 \
    | grep -E "^k=|started in" | tee $OUT/collect_scaling_paper_cuda.txt
  rm -rf /tmp/train
  NAVFUSION_TRACE_STARTUP=1 NAVFUSION_PROFILE_WORKERS=$OUT/prof_B train ${TRAIN10_S:-240} collector.sync=false \
    collector.decisions_per_batch=$DPB_B ppo.minibatch_size=$MB_B
  mv $OUT/metrics.csv $OUT/metrics_B.csv 2>/dev/null
elif [ "${PHASE:-1}" = 9 ]; then
  # The collector's peer on 1 and 16 processes, then two asynchronous paper-preset trainings of
  # TRAIN9_S seconds each (the workers' policy on CUDA through navfusion.rl.device_policy, worker
  # 0 profiled): decisions_per_batch DPB_A / minibatch MB_A, then DPB_B / MB_B.
  : ${DPB_A:=60} ${MB_A:=32} ${DPB_B:=120} ${MB_B:=64}
  lscpu | grep -E "^(Model name|L3)" | tee $OUT/lscpu.txt
  [ "${PEER_S:-90}" != 0 ] && timeout ${PEER_S:-90} python $REPO/benchmarks/agent_scaling.py --workers 1,16 --peer ${PEER_FRAMES:-1500} | tee $OUT/peer_scaling.txt
  [ "${CUDA_SCALING_S:-100}" != 0 ] && NAVFUSION_TRACE_STARTUP=1 timeout ${CUDA_SCALING_S:-100} python $REPO/benchmarks/bench_collect.py \
    --scaling 1,16 --frames ${SCALING_FRAMES:-4800} --async --policy-device cuda 2>&1 | grep -E "^k=|started in" | tee $OUT/collect_scaling_cuda.txt
  for run in A B; do
    dpb=DPB_$run mb=MB_$run; dpb=${!dpb}; mb=${!mb}
    [ "$dpb" = 0 ] && continue
    rm -rf /tmp/train
    NAVFUSION_TRACE_STARTUP=1 NAVFUSION_PROFILE_WORKERS=$OUT/prof_$run train ${TRAIN9_S:-200} collector.sync=false \
      collector.decisions_per_batch=$dpb ppo.minibatch_size=$mb
    mv $OUT/metrics.csv $OUT/metrics_$run.csv 2>/dev/null
  done
elif [ "${PHASE:-1}" = 8 ]; then
  # The collector scaling's peer (the plain agent loop with random goals) on 1 and 16
  # processes, then asynchronous paper-preset training for ASYNC_S seconds, start-up traced.
  lscpu | grep -E "^(Model name|L3)" | tee $OUT/lscpu.txt
  timeout ${PEER_S:-90} python $REPO/benchmarks/agent_scaling.py --workers 1,16 --peer ${PEER_FRAMES:-1500} | tee $OUT/peer_scaling.txt
  rm -rf /tmp/train
  NAVFUSION_TRACE_STARTUP=1 train ${ASYNC_S:-300} collector.sync=false collector.decisions_per_batch=${ASYNC_DPB:-60}
  mv $OUT/metrics.csv $OUT/metrics_async.csv 2>/dev/null
elif [ "${PHASE:-1}" = 7 ]; then
  # After the start-up fix: scaling, where the workers' policy runs, asynchronous training.
  lscpu | grep -E "^(Model name|Thread|Core|Socket|CPU\(s\)|L3)" | tee $OUT/lscpu.txt
  pipe_check
  traced_scaling
  rm -rf /tmp/train
  NAVFUSION_TRACE_STARTUP=1 train ${ASYNC_S:-200} collector.sync=false collector.decisions_per_batch=${ASYNC_DPB:-60}
  cp /tmp/train/metrics.csv $OUT/metrics_async.csv 2>/dev/null
  rm -f $OUT/metrics.csv
  policy_devices
  timeout ${COMPARE_S:-150} python $REPO/benchmarks/bench_collect.py --points 4096 --map-size 240 --frames ${COMPARE_FRAMES:-1500} 2>&1 \
    | grep -vE "Warning|warn\(" | tail -4 | tee $OUT/collect_vs_peer_paper.txt
elif [ "${PHASE:-1}" = 6 ]; then
  lscpu | grep -E "^(Model name|Thread|Core|Socket|CPU\(s\)|L3)" | tee $OUT/lscpu.txt
  traced_scaling
  timeout ${COMPARE_S:-150} python $REPO/benchmarks/bench_collect.py --points 4096 --map-size 240 --frames ${COMPARE_FRAMES:-1500} 2>&1 \
    | grep -vE "Warning|warn\(" | tail -4 | tee $OUT/collect_vs_peer_paper.txt
elif [ "${PHASE:-1}" = 5 ]; then
  speed
  policy_devices
elif [ "${PHASE:-1}" = 4 ]; then
  policy_devices
elif [ "${PHASE:-1}" = 3 ]; then
  # Most wanted first: a call cut short by the device's time still returns what is in $OUT.
  speed
  rm -rf /tmp/train
  train ${ASYNC_S:-200} collector.sync=false collector.decisions_per_batch=${ASYNC_DPB:-60}
  cp /tmp/train/metrics.csv $OUT/metrics_async.csv 2>/dev/null
  if [ "${SYNC_S:-200}" != 0 ]; then
    rm -rf /tmp/train
    train ${SYNC_S:-200}
    cp /tmp/train/metrics.csv $OUT/metrics_sync.csv 2>/dev/null
  fi
  rm -f $OUT/metrics.csv
elif [ "${PHASE:-1}" = 1 ]; then
  # One core: the bare agent pipeline (corners, noisy predictor), the per-core reference.
  timeout 60 python $REPO/benchmarks/agent_scaling.py --workers 1 --episodes 4
  timeout ${SCALING_S:-330} python $REPO/benchmarks/bench_collect.py --scaling ${SCALING:-1,16} --frames 2400 2>&1 \
    | grep -vE "Warning|warn\(" | tail -4
  rm -rf /tmp/train
  train ${TRAIN_S:-300}
  ls /tmp/train
else
  train ${TRAIN_S:-300} resume=/tmp/train/checkpoint.pt
  cp /tmp/train/checkpoint.pt $OUT/ 2>/dev/null
  for a in learned fixed3d; do
    extra=""; [ $a = learned ] && extra="checkpoint=/tmp/train/checkpoint.pt"
    timeout ${EVAL_S:-120} python -m navfusion.evaluation.run agent=$a $extra episodes=200 sim.episodes_per_house=10 \
      workers=16 progress=false out=$OUT/eval_$a 2>&1 | grep -E "^\| \*\*all|steps in|Error"
  done
fi
ls -la $OUT
