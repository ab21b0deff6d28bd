#!/bin/bash
OUT=/work/main/runs/speed-1t
for s in 50003 50006; do
  for v in after1t after2t before2t; do
    case $v in
      after1t) wt=/work/wt-after; th=1 ;;
      after2t) wt=/work/wt-after; th= ;;
      before2t) wt=/work/wt-base; th= ;;
    esac
    cd $wt && env ${th:+OMP_NUM_THREADS=$th} PYTHONPATH=$wt /work/main/.venv/bin/python -m neusis.cli run --seed $s \
      --config benchmarks/configs/neusis-full-300s.toml --out $OUT/$v/runs/neusis-full-300s/$s \
      --quiet --force --cache-dir /work/main/cache > /dev/null 2>&1
    echo "$s $v $?"
  done
done
