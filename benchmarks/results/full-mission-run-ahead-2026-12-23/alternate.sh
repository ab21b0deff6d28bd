#!/bin/bash
# 12 full 300 s missions per variant, one at a time, the variants in turn for each seed:
#   before  the code before GRiD ran ahead (3062e18, worktree /work/wt-base), neusis-full-300s
#   after   GRiD one frame ahead (0230013, worktree /work/wt-after), neusis-full-300s
#   1hz     the same code, one camera frame per simulated second (neusis-1hz-full-300s)
OUT=/work/main/runs/speed-ra
for s in $(seq 50000 50011); do
  for v in before after 1hz; do
    case $v in
      before) wt=/work/wt-base; cfg=neusis-full-300s ;;
      after) wt=/work/wt-after; cfg=neusis-full-300s ;;
      1hz) wt=/work/wt-after; cfg=neusis-1hz-full-300s ;;
    esac
    cd $wt && PYTHONPATH=$wt /work/main/.venv/bin/python -m neusis.cli run --seed $s \
      --config benchmarks/configs/$cfg.toml --out $OUT/$v/runs/$cfg/$s \
      --quiet --force --cache-dir /work/main/cache > /dev/null 2>&1
    echo "$s $v $?"
  done
done
