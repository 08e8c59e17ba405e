#!/usr/bin/env bash
# The images built and run for real with podman (not in CI: it needs podman and root, and
# takes a few minutes). From the checkout, with ../shared beside it:
#
#   sudo docker/test.sh            # or as root; WORK=DIR keeps what it made in DIR
#
# 1. a base image: BASE if given (e.g. python:3.11-slim where a registry can be reached), else
#    Debian bookworm with python3 made by debootstrap from the system's Debian mirror
#    (localhost/debian-python:bookworm, made once);
# 2. a wheelhouse of the package's dependencies on the host, and both images built from it
#    with no network (`daemon` and the whole package);
# 3. the daemon in a container: its health check, the first answered init (cold start), a
#    sequence fed over the control socket from the host and answered by the reactive stub
#    agent, the case log on the mounted volume; then SIGTERM during two sequences: both end
#    incomplete in the log and the container exits 0;
# 4. docker/experiment-job.yaml's pod command run as the Job runs it, once per completion
#    index (3 shards, one container each, in parallel, one shared volume), merged with
#    `fakeserver experiment merge` and checked against the unsharded campaign (one container).
#
# Every container runs with --network none, or --network host talking to 127.0.0.1 only.
# It prints its figures and writes them to $WORK/figures.json.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
SHARED=${RCSS_SHARED:-$ROOT/../shared}
WORK=${WORK:-$(mktemp -d /tmp/fakeserver-docker-XXXXXX)}
BASE=${BASE:-}
IMAGE=${IMAGE:-localhost/rcss-fakeserver}
SHARDS=${SHARDS:-3}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
PORT=6000        # the image's defaults (its health check asks 6010)
CONTROL=6010
mkdir -p "$WORK"
cd "$ROOT"

say() { printf '\n== %s\n' "$*"; }
fail() { printf 'docker/test.sh: FAILED: %s\n' "$*" >&2; exit 1; }
now() { date +%s.%N; }
secs() { printf '%.1f' "$(echo "$2 - $1" | bc)"; }  # seconds from $1 to $2
containers=()
cleanup() {
    for c in "${containers[@]}"; do podman rm -f "$c" >/dev/null 2>&1 || true; done
}
trap cleanup EXIT

command -v podman >/dev/null || fail "podman is not installed (apt-get install -y podman runc)"
[ -d "$SHARED/data" ] || fail "no $SHARED/data (set RCSS_SHARED)"
# podman on these machines: runc (crun refuses hybrid cgroups) and ulimits under the hard
# limits; a user's own CONTAINERS_CONF is kept
if [ -z "${CONTAINERS_CONF:-}" ]; then
    export CONTAINERS_CONF=$WORK/containers.conf
    cat >"$CONTAINERS_CONF" <<'EOF'
[containers]
default_ulimits = [ "nofile=20000:20000", "nproc=32768:32768" ]
[engine]
runtime = "runc"
EOF
fi

say "base image"
if [ -z "$BASE" ]; then
    BASE=localhost/debian-python:bookworm
    if ! podman image exists "$BASE"; then
        command -v debootstrap >/dev/null || fail "debootstrap is not installed (or give BASE=)"
        rm -rf "$WORK/rootfs"
        debootstrap --variant=minbase --include=python3 bookworm "$WORK/rootfs" "$MIRROR" \
            >"$WORK/debootstrap.log" 2>&1 || fail "debootstrap (see $WORK/debootstrap.log)"
        tar -C "$WORK/rootfs" -c . | podman import -q - "$BASE" >/dev/null
        rm -rf "$WORK/rootfs"
    fi
fi
base_py=$(podman run --rm --network none --entrypoint python3 "$BASE" -c \
    'import sys; print("%d.%d" % sys.version_info[:2])')
echo "$BASE: Python $base_py"

say "wheelhouse and host environment (Python $base_py)"
PY=python$base_py
command -v "$PY" >/dev/null || PY=python3
[ "$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" = "$base_py" ] ||
    fail "the host needs Python $base_py to build wheels for the base"
rm -f docker/wheelhouse/*.whl
"$PY" -m venv "$WORK/venv"
quiet() { "$@" 2>&1 | { grep -v "^WARNING: Location" || true; }; }  # this machine's pip.conf
quiet "$WORK/venv/bin/pip" -q wheel . pip setuptools -w docker/wheelhouse
rm -rf build
quiet "$WORK/venv/bin/pip" -q install --no-index --find-links docker/wheelhouse .
FS=$WORK/venv/bin/fakeserver
HOSTPY=$WORK/venv/bin/python
ls docker/wheelhouse/*.whl | wc -l | xargs echo wheels:

say "build (no network)"
t0=$(now)
for target in daemon full; do  # the default image is the daemon; campaigns use :full
    tag=$([ $target = daemon ] && echo latest || echo $target)
    podman build --format docker --network none -f docker/Dockerfile --build-arg "BASE=$BASE" \
        --target $target -t "$IMAGE:$tag" . >"$WORK/build-$target.log" 2>&1 ||
        fail "podman build --target $target (see $WORK/build-$target.log)"
done
t1=$(now)
size() { podman image inspect --format '{{.Size}}' "$1"; }
base_mb=$(( $(size "$BASE") / 1000000 ))
daemon_mb=$(( $(size "$IMAGE:latest") / 1000000 ))
full_mb=$(( $(size "$IMAGE:full") / 1000000 ))
echo "built in $(secs "$t0" "$t1") s: base $base_mb MB; daemon $daemon_mb MB" \
     "(+$((daemon_mb - base_mb))); whole package $full_mb MB (+$((full_mb - base_mb)))"
[ "$(podman run --rm --network none --entrypoint id "$IMAGE:latest" -u)" = 10001 ] ||
    fail "the image does not run as uid 10001"

say "sequences on the host: stretches of the shared helios-base game"
"$FS" import "$SHARED/data/helios_base_l_7.jsonl.gz" -o "$WORK/cb.jsonl" >/dev/null
"$FS" sequence --case-base "$WORK/cb.jsonl" --episode helios_base_l_7 --from 100 --to 159 \
    -o "$WORK/seq.jsonl" >/dev/null
"$FS" sequence --case-base "$WORK/cb.jsonl" --episode helios_base_l_7 --from 300 --to 899 \
    -o "$WORK/long.jsonl" >/dev/null

"$HOSTPY" - "$PORT" "$CONTROL" <<'EOF' || fail "ports $PORT/udp or $CONTROL/tcp on 127.0.0.1 are taken"
import socket, sys
u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); u.bind(("127.0.0.1", int(sys.argv[1])))
t = socket.socket(); t.bind(("127.0.0.1", int(sys.argv[2])))
EOF

say "the daemon in a container (--network host, 127.0.0.1 only)"
DATA=$WORK/data
rm -rf "$DATA" && mkdir -p "$DATA" && chown 10001 "$DATA"
t0=$(now)
# (podman without systemd says it cannot set the health check's timer: it is run by hand below)
podman run -d --name fakeserver-test --network host -v "$DATA:/data" "$IMAGE:latest" \
    --host 127.0.0.1 --control-host 127.0.0.1 --log-format json >/dev/null 2>"$WORK/run.log"
containers+=(fakeserver-test)
# the first answered init: what an agent started with the container waits for
cold=$("$HOSTPY" - "$PORT" "$t0" <<'EOF'
import socket, sys, time
port, t0 = int(sys.argv[1]), float(sys.argv[2])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.settimeout(0.05)
for _ in range(400):  # 20 s at most
    s.sendto(b"(init Probe (version 19))\0", ("127.0.0.1", port))
    try:
        data, peer = s.recvfrom(8192)
    except (socket.timeout, ConnectionRefusedError):
        continue
    if data.startswith(b"(init "):
        print(f"{time.time() - t0:.2f}")
        s.sendto(b"(bye)\0", peer)
        break
else:
    sys.exit(1)
EOF
) || fail "no answered init within 20 s ($(podman logs fakeserver-test 2>&1 | tail -3))"
echo "cold start to the first answered init: $cold s"
for _ in $(seq 40); do
    podman healthcheck run fakeserver-test >/dev/null 2>&1 && break
    sleep 0.25
done
podman healthcheck run fakeserver-test >/dev/null || fail "the health check fails"
echo "health check: healthy"

say "feed from the host, answered by the reactive stub agent"
"$HOSTPY" -m expert_adapters.stub --host 127.0.0.1 --port "$PORT" --team Stub \
    --policy reactive --max-seconds 15 >"$WORK/stub.log" 2>&1 &
stub=$!
"$FS" feed --inline "$WORK/seq.jsonl" --wait --timeout 60 --control-host 127.0.0.1 --control-port "$CONTROL"
wait "$stub" || fail "the stub agent (see $WORK/stub.log)"  # it says (bye) after 15 s
"$HOSTPY" - "$DATA/cases.jsonl" "$WORK/seq.jsonl" <<'EOF' || fail "the case log on the volume"
import json, sys
lines = [json.loads(x) for x in open(sys.argv[1])]
problems = json.loads(open(sys.argv[2]).readline())["problems"]
cases = [x for x in lines if x.get("kind") == "case"]
ends = [x for x in lines if x.get("kind") == "sequence_end"]
assert lines[0]["kind"] == "caselog", lines[0]
assert len(cases) == problems, (len(cases), problems)
assert len(ends) == 1 and ends[0]["complete"], ends
answered = sum(c["action"]["name"] != "none" for c in cases)
print(f"case log on the volume: {len(cases)} cases, complete; {answered} with a body command")
EOF

say "SIGTERM while two sequences run"
for _ in 1 2; do  # (two teams are on the field already: the probe's and Stub)
    "$HOSTPY" -m expert_adapters.stub --host 127.0.0.1 --port "$PORT" --team Stub \
        --policy reactive --max-seconds 60 >>"$WORK/stub.log" 2>&1 &
done
sleep 1
"$FS" feed --inline "$WORK/long.jsonl" "$WORK/long.jsonl" --control-host 127.0.0.1 --control-port "$CONTROL" >/dev/null
sleep 3
t0=$(now)
podman stop -t 20 fakeserver-test >/dev/null 2>>"$WORK/run.log"
t1=$(now)
code=$(podman inspect --format '{{.State.ExitCode}}' fakeserver-test)
[ "$code" = 0 ] || fail "exit code $code after SIGTERM"
echo "stopped in $(secs "$t0" "$t1") s, exit code 0"
"$HOSTPY" - "$DATA/cases.jsonl" <<'EOF' || fail "the case log after SIGTERM"
import json, sys
lines = [json.loads(x) for x in open(sys.argv[1])]
ends = [x for x in lines if x.get("kind") == "sequence_end"][1:]
assert len(ends) == 2 and not any(e["complete"] for e in ends), ends
assert lines[-2:] == ends[-2:] or lines[-1] in ends, lines[-1]
n = {e["feed"]: e["presented"] for e in ends}
print(f"last records: both sequences incomplete ({ends[0]['reason']}), presented {sorted(n.values())} of {ends[0]['problems']}")
EOF
wait 2>/dev/null || true

say "the Kubernetes Job's pod command, $SHARDS shards in parallel, and the whole campaign"
CAMP=$WORK/campaign
WHOLE=$WORK/whole
rm -rf "$CAMP" "$WHOLE" && mkdir -p "$CAMP" "$WHOLE"
cp "$WORK/cb.jsonl" "$CAMP/casebase.jsonl" && cp "$WORK/cb.jsonl" "$WHOLE/casebase.jsonl"
chown -R 10001 "$CAMP" "$WHOLE"
script=$("$HOSTPY" - docker/experiment-job.yaml <<'EOF'
import re, sys
text = open(sys.argv[1]).read()
body = re.search(r"args:\n\s+- >-\n((?:\s{14}.*\n)+)", text).group(1)
print(" ".join(line.strip() for line in body.splitlines()))
EOF
)
echo "pod command: $script"
pod() {  # completion index, shards, volume: one pod as the Job runs it
    podman run --rm --network none --user 10001 -w /campaign -v "$3:/campaign" \
        -e "JOB_COMPLETION_INDEX=$1" -e "SHARDS=$2" -e EXPERT=stub-memory \
        --entrypoint /bin/sh "$IMAGE:full" -c "$script" >"$WORK/pod-$(basename "$3")-$1.log" 2>&1
}
t0=$(now)
pids=()
for k in $(seq 0 $((SHARDS - 1))); do pod "$k" "$SHARDS" "$CAMP" & pids+=($!); done
for p in "${pids[@]}"; do wait "$p" || fail "a pod failed (see $WORK/pod-campaign-*.log)"; done
t1=$(now)
pod 0 1 "$WHOLE" || fail "the unsharded campaign (see $WORK/pod-whole-0.log)"
t2=$(now)
podman run --rm --network none --user 10001 -v "$CAMP:/campaign" --entrypoint fakeserver \
    "$IMAGE:full" experiment merge $(cd "$CAMP" && ls -d shard-* | sed 's|^|/campaign/|') \
    -o /campaign/merged >"$WORK/merge.log" 2>&1 || fail "the merge (see $WORK/merge.log)"
"$HOSTPY" - "$CAMP/merged" "$WHOLE/shard-1" "$CAMP" <<'EOF' || fail "the merge is not the whole campaign"
import json, pathlib, sys
merged, whole, camp = (pathlib.Path(a) for a in sys.argv[1:])
m = json.loads((merged / "report.json").read_text())["scores"]
w = json.loads((whole / "report.json").read_text())["scores"]
assert set(m) == set(w), (set(m), set(w))
for key in m:
    for field in ("scored", "runs", "pooled_all", "paper_f"):
        assert m[key][field] == w[key][field], (key, field)
ids = lambda f: sorted(json.loads(x)["id"] for x in f.open() if '"kind":"sequence"' in x.replace(" ", ""))
parts = sorted(i for d in camp.glob("shard-*") for i in ids(d / "sequences.jsonl"))
assert parts == ids(whole / "sequences.jsonl") and parts, "the shards' sequences"
f = {k: round(v["paper_f"]["mean"], 3) for k, v in m.items()}
print(f"merge = whole: {len(parts)} sequences; {f}")
EOF
shards_s=$(secs "$t0" "$t1")
whole_s=$(secs "$t1" "$t2")
echo "$SHARDS shards in parallel: $shards_s s; the whole campaign in one pod: $whole_s s"

cat >"$WORK/figures.json" <<EOF
{"base": "$BASE", "base_mb": $base_mb, "daemon_mb": $daemon_mb, "full_mb": $full_mb,
 "daemon_over_base_mb": $((daemon_mb - base_mb)), "full_over_base_mb": $((full_mb - base_mb)),
 "cold_start_s": $cold, "shards": $SHARDS,
 "shards_s": $shards_s, "whole_s": $whole_s}
EOF
say "passed; figures in $WORK/figures.json"
cat "$WORK/figures.json"
