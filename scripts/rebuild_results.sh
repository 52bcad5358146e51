#!/usr/bin/env bash
# Rebuild every committed report under docs/results/ from its committed records, into a scratch folder, and compare
# it file by file with what is committed (the reports and comparisons are deterministic: fixed bootstrap seeds).
#
#   bash scripts/rebuild_results.sh            # exit 0 when every rebuilt file is byte-identical
#   KEEP=1 bash scripts/rebuild_results.sh     # keep the scratch folder for a look at the differences
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 MPLBACKEND=Agg
out="$(mktemp -d)"
[ -n "${KEEP:-}" ] || trap 'rm -rf "$out"' EXIT
R=docs/results
rec() { echo "$R/$1/records/$2"; }

for dir in "$R"/*/; do
  name="$(basename "$dir")"
  [ -d "$dir/records" ] || continue
  for records in "$dir"records/*/; do
    grid="$(basename "$records")"
    mkdir -p "$out/$name"
    if [ -f "$dir/plateau.md" ]; then
      mixed=()  # a committed plateau report that lists several data versions was made with --allow-mixed-data
      grep -q '"data versions"' "$dir/plateau.json" && mixed=(--allow-mixed-data)
      "$PY" -m sb3_cfp.experiments plateau "$records" --out "$out/$name" "${mixed[@]}" >/dev/null
    else
      "$PY" -m sb3_cfp.experiments report "$records" --out "$out/$name" >/dev/null
    fi
  done
done
cmp_() { "$PY" -m sb3_cfp.experiments compare "$(rec "$1" "$2")" "$(rec "$3" "$4")" --field-a "$5" --field-b "$6" \
  --out "$out/$7" >/dev/null; }
cmp_ lift cpu_study_lift lift_control cpu_study_lift_control online offline lift_control/compare_with_study.md
cmp_ lift_long cpu_study_lift_long lift cpu_study_lift online@10000 online@10000 lift_long/compare_with_study_at_10k.md
cmp_ lift_long_warmup0 cpu_study_lift_long_warmup0 lift_long cpu_study_lift_long online online \
  lift_long_warmup0/compare_with_2k_warmup.md
cmp_ cube cpu_study_cube cube_control cpu_study_cube_control online offline cube_control/compare_with_study.md
cmp_ cube_long cpu_study_cube_long cube cpu_study_cube online@10000 online@10000 cube_long/compare_with_study_at_10k.md
cmp_ cube_long cpu_study_cube_long cube_long_control cpu_study_cube_long_control online offline \
  cube_long_control/compare_with_long.md
cmp_ cube_triple cpu_study_cube_triple cube_triple_control cpu_study_cube_triple_control online offline \
  cube_triple_control/compare_with_study.md
cmp_ cube_qcfql cpu_study_cube_qcfql cube_qcfql_control cpu_study_cube_qcfql_control online offline \
  cube_qcfql_control/compare_with_study.md
cmp_ plateau_cube_25demos plateau_study_cube_25demos plateau_cube_25demos_control plateau_study_cube_25demos_control \
  online offline plateau_cube_25demos_control/compare_with_study.md
cmp_ plateau_cube_25demos_warmup_qloss plateau_warmup_qloss_cube_25demos plateau_cube_25demos plateau_study_cube_25demos \
  online online plateau_cube_25demos_warmup_qloss/compare_with_study.md
cmp_ plateau_cube_25demos_warmup_steps plateau_warmup_steps_cube_25demos plateau_cube_25demos plateau_study_cube_25demos \
  online online plateau_cube_25demos_warmup_steps/compare_with_study.md
cmp_ plateau_cube_25demos_warmup_steps plateau_warmup_steps_cube_25demos plateau_cube_25demos plateau_study_cube_25demos \
  start start plateau_cube_25demos_warmup_steps/compare_with_study_after_warmup.md
# the critic-mismatch verdicts on the plateau study's O2O models against its outcome, per verdict basis
for basis in reference absolute; do
  mkdir -p "$out/critic_mismatch_plateau_cube_25demos/agreement_$basis"
  "$PY" -m sb3_cfp.experiments agreement "$R"/critic_mismatch_plateau_cube_25demos/verdicts/"$basis"_fql_seed*.json \
    --study "$(rec plateau_cube_25demos plateau_study_cube_25demos)" \
    --out "$out/critic_mismatch_plateau_cube_25demos/agreement_$basis" >/dev/null
done
# the overview reads the reports and comparisons: from the rebuilt ones
cp "$R/overview.yml" "$out/overview.yml"
"$PY" -m sb3_cfp.experiments overview "$out/overview.yml" --out "$out/overview" >/dev/null

status=0
while IFS= read -r -d '' committed; do
  rel="${committed#"$R"/}"
  case "$rel" in */records/* | */verdicts/*) continue ;; esac  # the inputs
  if [ ! -f "$out/$rel" ]; then
    echo "not rebuilt: $R/$rel"; status=1
  elif ! cmp -s "$committed" "$out/$rel"; then
    echo "differs: $R/$rel"; status=1
  fi
done < <(find "$R" -type f -print0 | sort -z)
[ -n "${KEEP:-}" ] && echo "rebuilt in $out"
[ "$status" = 0 ] && echo "OK: every report under $R rebuilt byte-identical from its records"
exit "$status"
