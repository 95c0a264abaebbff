#!/usr/bin/env bash
# Runs every randomised test RUNS times with fresh random cases (FORCEFUSE_FRESH_CASES=1),
# counts passes, and keeps each run's printed margins under OUT (default target/fresh-cases) so
# the worst case over all fresh cases can be read off:
#
#   tools/fresh_cases.sh [RUNS [module::name …]]     # default 200 runs of every test below
#
# A property test that fails writes its case to tests/integration/<module>.proptest-regressions.
# So that one failure does not make every later run replay it (and count as a failure), the
# script restores that file after each run and collects the new cases in
# OUT/<module>.new-regressions: add those lines to the regressions file and commit them.
# A seeded test that fails prints `FORCEFUSE_TEST_SEED=…`, which replays it.
set -uo pipefail
cd "$(dirname "$0")/.."
runs=${1:-200}
out=${OUT:-target/fresh-cases}
mkdir -p "$out"
# Tests of the integration-test crate (tests/integration/), as module::name.
all=(
  "riccati_reference::riccati_residuals_on_random_systems"
  "lti_reference::c2d_d2c_round_trip"
  "lti_reference::logm_inverts_expm_and_roots_invert_expansion"
  "ident_proptest::oe_recovers_random_stable_systems"
  "calibration_proptest::calibration_meets_the_bars_on_random_scenarios"
  "observer_experiments::random_scenarios_meet_every_bar_on_every_axis"
)
shift || true
tests=("${@:-${all[@]}}")
cargo test --release --no-run --quiet --test integration || exit 1
status=0
for name in "${tests[@]}"; do
  pass=0
  log="$out/${name/::/.}.log"
  regressions="tests/integration/${name%%::*}.proptest-regressions"
  saved="$out/${name%%::*}.saved-regressions"
  : >"$log"
  for ((i = 1; i <= runs; i++)); do
    [[ -f $regressions ]] && cp "$regressions" "$saved" || rm -f "$saved"
    run=$(FORCEFUSE_FRESH_CASES=1 cargo test --release --quiet --test integration -- --exact \
      "$name" --nocapture 2>&1)
    rc=$?
    printf '%s\n' "$run" >>"$log"
    # A misspelt name runs no test and still exits 0: count a pass only when the test ran.
    if [[ $rc -eq 0 && $run == *"test result: ok. 1 passed"* ]]; then
      pass=$((pass + 1))
    else
      status=1
    fi
    if [[ -f $regressions ]] && ! cmp -s "$regressions" "$saved" 2>/dev/null; then
      grep '^cc ' "$regressions" | grep -vxF -f <(grep '^cc ' "$saved" 2>/dev/null || true) \
        >>"$out/${name%%::*}.new-regressions"
      if [[ -f $saved ]]; then cp "$saved" "$regressions"; else rm -f "$regressions"; fi
    fi
  done
  echo "$name: $pass passed, $((runs - pass)) failed (fresh cases; margins in $log)"
done
exit $status
