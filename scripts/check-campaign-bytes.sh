#!/bin/bash
# `make test`, with the shipped binary (`cargo build --release`, whose dependencies' features
# are not those of the test build: docs/campaigns.md, "On a cluster"): the smoke campaign run as
# one process and as three shards merged gives the same rows, byte for byte.
set -euo pipefail
EXO_RUN=${EXO_RUN:-$(pwd)/target/release/exo-run}
CAMPAIGN=${CAMPAIGN:-$(pwd)/problems/campaigns/smoke.toml}
work=$(mktemp -d /tmp/exo-campaign-bytes.XXXXXX)
trap 'rm -rf "$work"' EXIT
"$EXO_RUN" campaign "$CAMPAIGN" -o "$work/single" --jobs 2 > /dev/null 2>&1
for i in 0 1 2; do
  "$EXO_RUN" campaign "$CAMPAIGN" -o "$work/shard-$i" --shard "$i/3" --jobs 1 > /dev/null 2>&1
done
"$EXO_RUN" campaign merge "$work"/shard-* -o "$work/merged" > /dev/null 2>&1
if ! cmp "$work/single/runs.jsonl" "$work/merged/runs.jsonl"; then
  diff "$work/single/runs.jsonl" "$work/merged/runs.jsonl" || true
  echo "check-campaign-bytes: three merged shards differ from the single process" >&2
  exit 1
fi
echo "check-campaign-bytes: three merged shards == the single process, byte for byte"
