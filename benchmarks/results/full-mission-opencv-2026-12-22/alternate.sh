#!/bin/bash
# 12 full 300 s missions, before/after alternating, one at a time.
for s in $(seq 50000 50011); do
  for v in before after; do
    cd /work/wt-$v && PYTHONPATH=/work/wt-$v /work/main/.venv/bin/python -m neusis.cli run --seed $s \
      --config benchmarks/configs/neusis-full-300s.toml --out /work/main/runs/speed-cv/$v/runs/neusis-full-300s/$s \
      --quiet --force --cache-dir /work/main/cache > /dev/null 2>&1
    echo "$s $v $?"
  done
done
