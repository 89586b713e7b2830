#!/usr/bin/env bash
# A hostile user's probe of the release binaries (issue 20's bar): bad inputs, faults and
# interruptions. Each case prints PASS or FAIL; FAIL is a panic, an abort, a hang, lost work or
# nonsense accepted silently. Usage: docs/dev-notes/probe.sh [SCRATCH_DIR]
# (after `cargo build --release --bin veer --examples`).
set -u
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BIN=${VEER_BIN:-$ROOT/target/release/veer}
EX=$ROOT/target/release/examples
S=${1:-$(mktemp -d)}
mkdir -p "$S"
fails=0
pass() { echo "PASS $1"; }
fail() { echo "FAIL $1: $2"; fails=$((fails + 1)); }
# expect_err NAME WORD CMD...: the command fails cleanly (exit 1 or 2, no panic/abort/hang) and
# its message contains WORD.
expect_err() {
  local name=$1 word=$2; shift 2
  local out rc
  out=$(timeout 120 "$@" 2>&1 </dev/null); rc=$?
  if [ $rc -eq 124 ]; then fail "$name" "hang"; return; fi
  if [ $rc -eq 0 ]; then fail "$name" "accepted: ${out:0:300}"; return; fi
  if [ $rc -gt 2 ] || grep -q "panicked" <<<"$out"; then fail "$name" "rc $rc: ${out:0:300}"; return; fi
  grep -qi -- "$word" <<<"$out" || { fail "$name" "message lacks '$word': ${out:0:300}"; return; }
  pass "$name"
}
expect_ok() {
  local name=$1; shift
  local out rc
  out=$(timeout 300 "$@" 2>&1 </dev/null); rc=$?
  [ $rc -eq 0 ] && ! grep -q panicked <<<"$out" && pass "$name" || fail "$name" "rc $rc: ${out:0:300}"
}

# --- a short run, killed past a checkpoint -------------------------------------------------
cat > "$S/short.toml" <<'T'
total_steps = 6000
eval_every_steps = 300
eval_episodes = 2
final_eval_episodes = 2
checkpoint_every_steps = 150
demo_episodes = 3
[env]
max_steps = 50
[sac]
net_arch = [16, 16]
batch_size = 16
learning_starts = 0
T
TRAIN=("$BIN" train --guidance rrt --seed 9 --config "$S/short.toml")
rm -rf "$S/base"
"${TRAIN[@]}" --out "$S/base" >/dev/null 2>&1 &
pid=$!
for _ in $(seq 600); do
  t=$(tail -1 "$S"/base/*/timing.csv 2>/dev/null | cut -d, -f1)
  [ "${t:-0}" -ge 300 ] 2>/dev/null && break
  sleep 0.1
done
sleep 0.2; kill -9 $pid; wait $pid 2>/dev/null
RUN=$(ls -d "$S"/base/*/ | head -1); NAME=$(basename "$RUN")
fault() { # fault NAME WORD SHELL-SNIPPET: copy the run, damage it, --resume must refuse, logs untouched
  local d="$S/f_$1"; rm -rf "$d"; mkdir -p "$d"; cp -r "$RUN" "$d/"
  (cd "$d/$NAME" && eval "$3")
  local before; before=$(cat "$d/$NAME"/*.csv "$d/$NAME"/*.jsonl 2>/dev/null | md5sum)
  expect_err "resume: $1" "$2" "${TRAIN[@]}" --out "$d" --resume
  [ "$(cat "$d/$NAME"/*.csv "$d/$NAME"/*.jsonl 2>/dev/null | md5sum)" = "$before" ] || fail "resume: $1" "logs changed"
  [ "$(ls "$d" | wc -l)" -eq 1 ] || fail "resume: $1" "a new run folder appeared"
}
fault "demos.bin removed" demos.bin 'rm checkpoints/latest/demos.bin'
fault "replay.bin cut" replay.bin 'truncate -s -64 checkpoints/latest/replay.bin'
fault "logs.json removed" logs.json 'rm checkpoints/latest/logs.json'
fault "manifest removed" manifest.json 'rm checkpoints/latest/manifest.json'
fault "rng state edited" trainer.json 'sed -i "0,/\"stream\": /s//\"stream\": 1/" checkpoints/latest/trainer.json; grep -q "\"stream\": 1" checkpoints/latest/trainer.json || sed -i "s/\"num_episodes\": /\"num_episodes\": 7/" checkpoints/latest/trainer.json'
fault "timing.csv cut short" timing.csv 'head -n 1 timing.csv > t && mv t timing.csv'
fault "checkpoints folder removed" checkpoints 'rm -rf checkpoints'
fault "checkpoint replaced by a file" latest 'rm -rf checkpoints/latest && echo x > checkpoints/latest'
fault "config.toml edited" seed 'sed -i "s/^seed = 9/seed = 10/" config.toml'
fault "config.toml unreadable" config.toml 'echo "[[[" > config.toml'
d="$S/f_other_config"; rm -rf "$d"; mkdir -p "$d"; cp -r "$RUN" "$d/"
sed 's/net_arch = \[16, 16\]/net_arch = [16, 8]/' "$S/short.toml" > "$S/other.toml"
expect_err "resume: another --config" net_arch "$BIN" train --guidance rrt --seed 9 --config "$S/other.toml" --out "$d" --resume

# A crash between the checkpoint's two renames leaves latest.old: that resumes.
# The run was killed mid-way.
[ -f "$RUN/summary.json" ] && fail "probe setup" "the base run finished before the kill"
d="$S/f_old"; rm -rf "$d"; mkdir -p "$d"; cp -r "$RUN" "$d/"; mv "$d/$NAME/checkpoints/latest" "$d/$NAME/checkpoints/latest.old"
expect_ok "resume from latest.old" "${TRAIN[@]}" --out "$d" --resume
# Two processes at once: one trains, the other is refused; no duplicated rows.
d="$S/f_two"; rm -rf "$d"; mkdir -p "$d"; cp -r "$RUN" "$d/"
"${TRAIN[@]}" --out "$d" --resume >"$S/two1.log" 2>&1 & p1=$!
sleep 0.5
"${TRAIN[@]}" --out "$d" --resume >"$S/two2.log" 2>&1; r2=$?
wait $p1; r1=$?
if [ $r1 -eq 0 ] && [ $r2 -ne 0 ] && grep -q "another process" "$S/two2.log"; then pass "two resumes at once"; else fail "two resumes at once" "rc $r1/$r2: $(cat "$S/two2.log" | head -3)"; fi
dups=$(tail -n +2 "$d/$NAME/metrics.csv" | sort | uniq -d | wc -l)
[ "$dups" -eq 0 ] && pass "no duplicated metrics rows" || fail "no duplicated metrics rows" "$dups duplicated"
# Killed after the summary, before the report.
rm -f "$d/$NAME/report.md"
expect_ok "finished run, report missing" "${TRAIN[@]}" --out "$d" --resume
[ -f "$d/$NAME/report.md" ] && pass "report written on resume" || fail "report written on resume" "no report.md"
# A corrupted final model: eval names the file.
printf '\x00' | dd of="$d/$NAME/model/agent/actor.safetensors" bs=1 seek=40 conv=notrunc 2>/dev/null
expect_err "eval: damaged model" actor.safetensors "$BIN" eval --episodes 1 --run "$d/$NAME"
# A bad line in eval.jsonl: reported, named, not fatal.
sed -i '1s/.*/{"step": oops/' "$d/$NAME/eval.jsonl"
out=$("$BIN" report "$d/$NAME" 2>&1); rc=$?
[ $rc -eq 0 ] && grep -q "eval.jsonl:1" <<<"$out" && grep -q "eval.jsonl:1" "$d/$NAME/report.md" && pass "report: bad eval line named" || fail "report: bad eval line named" "rc $rc: ${out:0:300}"

# --- no obstacles, DDPG: the infinite distance reads back -----------------------------------
sed 's/^\[env\]/[env]\nobstacles = []/; s/^\[sac\]/[ddpg]/; s/^demo_episodes = 3//' "$S/short.toml" > "$S/empty.toml"
rm -rf "$S/empty"
expect_ok "no obstacles: trains" "$BIN" train --algo ddpg --guidance none --seed 1 --config "$S/empty.toml" --out "$S/empty"
expect_ok "no obstacles: resume says finished" "$BIN" train --algo ddpg --guidance none --seed 1 --config "$S/empty.toml" --out "$S/empty" --resume
expect_ok "no obstacles: report" "$BIN" report "$S/empty"

# --- configuration --------------------------------------------------------------------------
cfg() { printf '%b\n' "$2" > "$S/c.toml"; expect_err "config: $1" "$3" "$BIN" train --steps 10 --config "$S/c.toml" --out "$S/cfg"; }
cfg "reward weight nan" '[env.reward]\nsmoothness_weight = nan' "smoothness_weight"
cfg "success bonus inf" '[env.reward]\nsuccess_bonus = inf' "success_bonus"
cfg "action scale inf" '[env.action]\nscale = inf' "scale"
cfg "huge ddpg net" 'algo = "ddpg"\n[ddpg]\nnet_arch = [1000000, 1000000]' "net_arch"
cfg "huge buffer" '[sac]\nbuffer_size = 1000000000000000' "buffer_size"
cfg "huge threads" 'threads = 100000000' "threads"
cfg "huge demos" 'demo_episodes = 1000000000000' "demo_episodes"
cfg "huge episodes" '[env]\nmax_steps = 100000000000' "max_steps"
cfg "target out of reach" '[env]\ntarget_m = [3.0, 0.0, 0.5]' "target"
cfg "sphere on the start pose" '[[env.obstacles]]\nradius_m = 0.3\nspeed_mps = 0.0\nphase = 0.0\nstart_m = [0.0, 0.0, 0.9]\nend_m = [0.0, 0.0, 0.9]' "obstacle"
cfg "gamma nan" '[sac]\ngamma = nan' "gamma"
expect_err "negative --seed" "-1" "$BIN" train --seed -1 --steps 10
expect_err "negative --episodes" "-3" "$BIN" eval --episodes -3 --run "$RUN"

# --- URDF -----------------------------------------------------------------------------------
urdf() { printf '%s' "$2" > "$S/u.urdf"; expect_err "urdf: $1" "$3" "$EX/fk" "$S/u.urdf"; }
link='<link name="a"/><link name="b"/>'
urdf "5000 nested elements" "<robot name=\"r\">$(printf '<x>%.0s' $(seq 5000))$(printf '</x>%.0s' $(seq 5000))</robot>" "deep"
urdf "prismatic without limit" "<robot name=\"r\">$link<joint name=\"j\" type=\"prismatic\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 1\"/></joint></robot>" "limit"
urdf "effort inf" "<robot name=\"r\">$link<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"inf\" velocity=\"1\"/></joint></robot>" "effort"
urdf "lower nan" "<robot name=\"r\">$link<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 1\"/><limit lower=\"nan\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>" "lower"
urdf "axis 1e300" "<robot name=\"r\">$link<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>" "axis"
urdf "origin 1e200" "<robot name=\"r\">$link<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><origin xyz=\"1e200 0 0\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>" "origin"
head -c 20000000 /dev/zero | tr '\0' ' ' > "$S/big.urdf"; expect_err "urdf: 20 MB" "bytes long" "$EX/fk" "$S/big.urdf"
out=$(echo "0 0 0 0 0 0 0 1e300 0 0 0.1" | timeout 60 "$EX/distance" 2>&1); rc=$?
[ $rc -eq 0 ] && grep -q '"error"' <<<"$out" && ! grep -q panicked <<<"$out" && pass "distance: centre 1e300" || fail "distance: centre 1e300" "rc $rc: ${out:0:200}"

# --- closed stdout, negative numbers in the examples ----------------------------------------
for c in "$EX/plan --start 0,0,0,0,0,0,0 --goal 1,0.5,0,-1,0,0.5,0" "$BIN report $S/empty"; do
  timeout 120 $c 2>"$S/pipe.err" | head -c 1 >/dev/null; rc=${PIPESTATUS[0]}
  [ $rc -le 1 ] && ! grep -q panicked "$S/pipe.err" && pass "closed stdout: ${c##*/}" || fail "closed stdout: ${c##*/}" "rc $rc $(head -c 200 "$S/pipe.err")"
done
expect_err "plan --range-rad -1" "range" "$EX/plan" --start 0,0,0,0,0,0,0 --goal 1,0,0,0,0,0,0 --range-rad -1
expect_err "rollout --seed -1" "-1" "$EX/rollout" --seed -1

echo "$fails failure(s)"
exit $((fails > 0))
