#!/usr/bin/env bash
# Runs every randomised test RUNS times with fresh random cases (FORCEFUSE_FRESH_CASES=1),
# counts passes, and keeps each run's printed margins under OUT (default target/fresh-cases) so
# the worst case over all fresh cases can be read off:
#
#   tools/fresh_cases.sh [RUNS]          # default 200
#
# A property test that fails writes its case to tests/<file>.proptest-regressions: commit it.
# A seeded test that fails prints `FORCEFUSE_TEST_SEED=…`, which replays it.
set -uo pipefail
cd "$(dirname "$0")/.."
runs=${1:-200}
out=${OUT:-target/fresh-cases}
mkdir -p "$out"
tests=(
  "riccati_reference riccati_residuals_on_random_systems"
  "lti_reference c2d_d2c_round_trip"
  "lti_reference logm_inverts_expm_and_roots_invert_expansion"
  "ident_proptest oe_recovers_random_stable_systems"
  "calibration_proptest calibration_meets_the_bars_on_random_scenarios"
  "observer_experiments random_scenarios_meet_every_bar_on_every_axis"
)
cargo test --release --no-run --quiet --test riccati_reference --test lti_reference \
  --test ident_proptest --test calibration_proptest --test observer_experiments || exit 1
status=0
for entry in "${tests[@]}"; do
  read -r target name <<<"$entry"
  pass=0
  log="$out/$target.$name.log"
  : >"$log"
  for ((i = 1; i <= runs; i++)); do
    if FORCEFUSE_FRESH_CASES=1 cargo test --release --quiet --test "$target" -- --exact "$name" \
      --nocapture >>"$log" 2>&1; then
      pass=$((pass + 1))
    else
      status=1
    fi
  done
  echo "$target::$name: $pass passed, $((runs - pass)) failed (fresh cases; margins in $log)"
done
exit $status
