#!/usr/bin/env bash
# The .deb under a real systemd (252, Debian bookworm) as PID 1 in a systemd-nspawn container:
# install on a fresh root, set the latitude, start, survey against the simulator, and check
# READY, the watchdog (quiet when fed, restarting a frozen daemon), the control socket's group,
# reload good and bad, stop during a survey, the device cgroup (DeviceAllow= enforced, and a
# USB-serial node that appears after start admitted), then purge and compare the root's file
# list with the one before install.
#
# Usage: .ci/nspawn.sh target/debian/northfinder_<version>_<arch>.deb
# Idempotent: the debootstrapped root is cached as a tarball under target/nspawn/ (the first
# run takes ~2 min for debootstrap, later ones a few seconds to unpack it); every run boots a
# fresh copy and always tears it down. Prints "skipped: <why>" and exits 0 when this machine
# cannot do it at all (no apt, no mirror, no namespaces); any failed check exits 1.
set -euo pipefail
cd "$(dirname "$0")/.."
deb=$(realpath "${1:?usage: .ci/nspawn.sh PATH-TO-.deb}")
[ -f "$deb" ] || { echo "nspawn check FAILED: no package at $deb" >&2; exit 1; }
work=$(realpath -m target/nspawn)
t0=$SECONDS
say() { echo "[nspawn $((SECONDS - t0)) s] $*"; }
skip() { echo "skipped: nspawn systemd test: $*"; exit 0; }
fail() {
    echo "nspawn check FAILED: $*" >&2
    if [ -n "${pid1:-}" ]; then
        echo "--- journalctl -u northfinder (last 40 lines)" >&2
        in_ct journalctl -u northfinder --no-pager -n 40 >&2 || true
    fi
    exit 1
}

# ------------------------------------------------------------------ tools
if ! command -v systemd-nspawn >/dev/null || ! command -v debootstrap >/dev/null; then
    command -v apt-get >/dev/null || skip "no systemd-nspawn/debootstrap and no apt-get"
    started=$SECONDS
    (apt-get update -qq -o DPkg::Lock::Timeout=120 && DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -qq -o DPkg::Lock::Timeout=120 --no-install-recommends \
        systemd-container debootstrap) >"$work.apt.log" 2>&1 \
        || skip "apt-get could not install systemd-container debootstrap ($(tail -1 "$work.apt.log"))"
    say "installed systemd-container debootstrap in $((SECONDS - started)) s"
fi
[ "$(id -u)" = 0 ] || skip "needs root (debootstrap, namespaces)"

# ------------------------------------------------------------------ root filesystem (cached)
# The Debian mirror this machine's apt already uses, for the bookworm suite (deb822 .sources
# or one-line .list); no host name is written into this script.
mirror=$(
    { cat /etc/apt/sources.list.d/*.sources 2>/dev/null; echo; } | awk '
        /^[[:space:]]*$/ { if (deb && suite && uri) { print uri; exit } deb = suite = 0; uri = ""; next }
        /^Types:/ { deb = / deb( |$)/ }
        /^Suites:/ { suite = / bookworm( |$)/ }
        /^URIs:/ { uri = $2 }'
)
if [ -z "$mirror" ]; then
    mirror=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null \
        | awk '$1 == "deb" { for (i = 2; i <= NF; i++) if ($i !~ /^\[/ && $i ~ /:\/\//) { if ($(i+1) == "bookworm") { print $i; exit } break } }')
fi
[ -n "$mirror" ] || skip "no Debian bookworm mirror in /etc/apt/sources.list*"
includes=systemd,systemd-sysv,dbus
key=$(echo "bookworm minbase $includes $mirror" | sha256sum | cut -c1-12)
tarball=$work/bookworm-$key.tar
mkdir -p "$work"
if [ ! -s "$tarball" ]; then
    started=$SECONDS
    rm -rf "$work/bootstrap"
    debootstrap --variant=minbase --include="$includes" bookworm "$work/bootstrap" "$mirror" \
        >"$work/debootstrap.log" 2>&1 \
        || skip "debootstrap from $mirror failed ($(tail -1 "$work/debootstrap.log"))"
    tar -C "$work/bootstrap" -cf "$tarball.tmp" . && mv "$tarball.tmp" "$tarball"
    rm -rf "$work/bootstrap"
    say "debootstrapped bookworm ($includes) in $((SECONDS - started)) s, cached as $tarball"
fi
root=$work/root
rm -rf "$root"
mkdir -p "$root"
tar -C "$root" -xf "$tarball"
say "fresh root unpacked"

# ------------------------------------------------------------------ boot
nspawn_pid=""
pid1=""
teardown() {
    if [ -n "$nspawn_pid" ] && kill -0 "$nspawn_pid" 2>/dev/null; then
        kill -TERM "$nspawn_pid" 2>/dev/null || true # nspawn shuts the container down
        for _ in $(seq 50); do kill -0 "$nspawn_pid" 2>/dev/null || break; sleep 0.2; done
        kill -KILL "$nspawn_pid" 2>/dev/null || true
        wait "$nspawn_pid" 2>/dev/null || true
    fi
    rm -rf "$root"
}
trap teardown EXIT
# Without the unified hierarchy and the bpf system calls DevicePolicy=/DeviceAllow= and
# IPAddressDeny= are silently not enforced; without --keep-unit --register=no nspawn wants
# machined on a system bus this machine does not have.
SYSTEMD_NSPAWN_UNIFIED_HIERARCHY=1 systemd-nspawn --keep-unit --register=no \
    --private-network --system-call-filter=bpf --capability=CAP_BPF -b -D "$root" \
    </dev/null >"$work/boot.log" 2>&1 &
nspawn_pid=$!
for _ in $(seq 100); do
    pid1=$(pgrep -P "$nspawn_pid" | head -1 || true)
    [ -n "$pid1" ] && [ "$(cat /proc/"$pid1"/comm 2>/dev/null)" = systemd ] && break
    kill -0 "$nspawn_pid" 2>/dev/null || skip "systemd-nspawn exited at once: $(tail -3 "$work/boot.log" | tr '\n' ' ')"
    pid1=""
    sleep 0.1
done
[ -n "$pid1" ] || skip "no systemd in the container after 10 s: $(tail -3 "$work/boot.log" | tr '\n' ' ')"
in_ct() { nsenter -t "$pid1" -a "$@"; }
# systemctl answers once PID 1 has its private socket; then --wait blocks until boot is done.
state=""
end=$((SECONDS + 60))
while [ $SECONDS -lt $end ]; do
    state=$(in_ct timeout 60 systemctl is-system-running --wait 2>/dev/null || true)
    case $state in running | degraded) break ;; esac
    sleep 0.5
done
case $state in
    running | degraded) ;;
    *) skip "the container's systemd did not come up (state '$state'): $(tail -3 "$work/boot.log" | tr '\n' ' ')" ;;
esac
say "booted: $(in_ct systemctl --version | head -1), system $state"

# Helpers inside the container.
prop() { in_ct systemctl show -P "$1" northfinder.service; }
ctl() { in_ct timeout 60 /usr/bin/northfinder ctl --compact "$@"; }
log_since() { in_ct journalctl -u northfinder --no-pager -o cat --since "@$1"; }
wait_log() { # epoch pattern seconds: waits until the unit's log since epoch matches
    local end=$((SECONDS + $3))
    while [ $SECONDS -lt $end ]; do
        log_since "$1" | grep -qE "$2" && return 0
        sleep 0.3
    done
    return 1
}
wait_connected() { # seconds
    local end=$((SECONDS + $1))
    while [ $SECONDS -lt $end ]; do
        ctl status 2>/dev/null | grep -q '"connected":true' && return 0
        sleep 0.3
    done
    return 1
}
now() { in_ct date +%s; }
snapshot() { # the root's files (type, path, owner, mode) and account databases, sorted
    in_ct sh -c 'find / -xdev \( -path /proc -o -path /sys -o -path /dev -o -path /run \
            -o -path /tmp -o -path /root -o -path /var/log -o -path /var/cache \
            -o -path /var/lib/apt -o -path /var/lib/systemd -o -path "/var/lib/dpkg/*-old" \
            -o -path /var/lib/dpkg/status -o -path /var/lib/dpkg/available \
            -o -path /var/lib/dpkg/lock -o -path /var/lib/dpkg/lock-frontend \
            -o -path /var/lib/dpkg/triggers -o -path /var/lib/dpkg/updates \
            -o -path "/etc/*-" -o -path /etc/ld.so.cache \) -prune \
            -o -printf "%y %p %u:%g %m\n" | sort
        for f in /etc/passwd /etc/group /etc/shadow /etc/gshadow /var/lib/dpkg/statoverride; do
            [ -f "$f" ] && sed "s|^|$f: |" "$f" | sort
        done'
}

# ------------------------------------------------------------------ install
# Site users exist before the package: alice will be an operator, bob stays outside.
in_ct useradd -m alice
in_ct useradd -m bob
snapshot >"$work/before.txt"
cp "$deb" "$root/root/"
started=$SECONDS
in_ct env DEBIAN_FRONTEND=noninteractive apt-get install -y -q "/root/$(basename "$deb")" \
    >"$work/install.log" 2>&1 || fail "apt-get install: $(tail -5 "$work/install.log")"
say "apt-get install ./$(basename "$deb") in $((SECONDS - started)) s"
in_ct id -nG northfinder | grep -qw dialout || fail "user northfinder not in dialout"
[ "$(in_ct stat -c '%U:%G %a' /etc/northfinder/northfinder.toml)" = "root:northfinder 640" ] \
    || fail "config is $(in_ct stat -c '%U:%G %a' /etc/northfinder/northfinder.toml)"
[ "$(in_ct stat -c '%U:%G %a' /var/lib/northfinder)" = "northfinder:northfinder 750" ] \
    || fail "state dir is $(in_ct stat -c '%U:%G %a' /var/lib/northfinder)"
[ "$(in_ct systemctl is-enabled northfinder)" = enabled ] || fail "unit not enabled on install"
[ "$(prop ActiveState)" = inactive ] || fail "unit started before a latitude was set"
in_ct test -s /usr/share/man/man1/northfinder.1.gz || fail "no man page"
in_ct test -s /usr/share/bash-completion/completions/northfinder || fail "no bash completion"
grep -q 'set \[site\] latitude_deg' "$work/install.log" || fail "postinst did not say what to set"
echo "ok: installed: user northfinder (dialout), config root:northfinder 0640, enabled, not started, man page, completions"

# ------------------------------------------------------------------ site setup
# The config as an operator sets it: the latitude, the udev-named device, short dwells (the
# simulator runs 5x device time) so each survey takes a few seconds.
in_ct sed -i -e 's|^# latitude_deg = .*|latitude_deg = 60.5|' \
    -e 's|^device = .*|device = "/dev/northfinder-sonde"|' \
    -e 's|^settle_s = .*|settle_s = 1.0|' -e 's|^dwell_s = .*|dwell_s = 4.0|' \
    /etc/northfinder/northfinder.toml
in_ct grep -q '^latitude_deg = 60.5' /etc/northfinder/northfinder.toml || fail "could not set the latitude"
in_ct usermod -aG northfinder alice
# The shipped unit needs nothing for the simulator (DevicePolicy=closed always admits
# pseudo-terminals). For this test only a drop-in sets a 4 s watchdog, a 1 s restart delay and 5 s from the watchdog's SIGABRT to
# SIGKILL (a stopped process cannot act on SIGABRT). WatchdogSec=4s instead of 30 s is the same
# check in less time: the daemon takes its ping period from WATCHDOG_USEC (half of it), so the
# code path is the one 30 s takes, and 20 s without a restart is five watchdog periods (two
# minutes at 30 s are four), with a survey in them.
dropin=/etc/systemd/system/northfinder.service.d
in_ct mkdir -p "$dropin"
write_dropin() { # extra lines
    in_ct sh -c "cat >$dropin/test.conf" <<EOF
[Service]
WatchdogSec=4s
RestartSec=1s
TimeoutAbortSec=5s
$*
EOF
    in_ct systemctl daemon-reload
}
write_dropin ""
# The simulator, as a transient unit. udev does not run in a container (systemd-udevd needs a
# writable /sys), so the test makes by hand what 99-northfinder.rules makes: the name
# /dev/northfinder-sonde. The simulator runs as user northfinder so the pty node it opens is
# the daemon's to open (as dialout's 0660 is for a USB adapter), and publishes its link in its
# own runtime directory; /dev/northfinder-sonde points at that link, which follows the
# simulator when it serves a fresh pty after a host went away.
in_ct ln -sf /run/nf-sim/sonde /dev/northfinder-sonde
in_ct systemd-run -q --unit=nf-sim --property=User=northfinder --property=RuntimeDirectory=nf-sim \
    /usr/bin/northfinder simulate --link /run/nf-sim/sonde --time-scale 5 --latitude-deg 60.5 \
    --seed 7 >/dev/null
for _ in $(seq 50); do in_ct test -L /run/nf-sim/sonde && break; sleep 0.1; done
in_ct test -c /dev/northfinder-sonde || fail "simulator link /dev/northfinder-sonde -> $(in_ct readlink -f /dev/northfinder-sonde) is not a tty"

# ------------------------------------------------------------------ start: READY
boot_epoch=$(now)
started=$SECONDS
in_ct timeout 60 systemctl start northfinder || fail "systemctl start failed"
[ "$(prop Type)" = notify ] || fail "unit is not Type=notify"
[ "$(prop ActiveState)/$(prop SubState)" = active/running ] \
    || fail "after start: $(prop ActiveState)/$(prop SubState)"
# With Type=notify, `systemctl start` returns only once READY=1 arrived (else it would hang
# until TimeoutStartSec and fail): READY reached systemd.
echo "ok: READY reached systemd: start returned in $((SECONDS - started)) s, active/running"
log_since "$boot_epoch" | grep -q 'already exists but the mode is different' \
    && fail "ConfigurationDirectory mode mismatch logged"
in_ct journalctl -b --no-pager -o cat | grep -q 'already exists but the mode is different' \
    && fail "a directory mode mismatch was logged at start"
echo "ok: no ConfigurationDirectory mode mismatch logged"
wait_connected 20 || fail "daemon did not connect to the simulator"

# ------------------------------------------------------------------ surveys and the socket group
out=$(ctl survey --wait --label "nspawn root") || fail "survey as root: exit $? $out"
grep -q '"status":"accepted"' <<<"$out" || fail "survey as root not accepted: $out"
echo "ok: ctl survey --wait as root: accepted"
out=$(in_ct runuser -u alice -- timeout 60 /usr/bin/northfinder ctl --compact survey --wait \
    --label "nspawn alice") || fail "survey as group member alice: exit $? $out"
grep -q '"status":"accepted"' <<<"$out" || fail "survey as alice not accepted: $out"
echo "ok: ctl survey --wait as alice (group northfinder): accepted"
if out=$(in_ct runuser -u bob -- timeout 20 /usr/bin/northfinder ctl survey --wait 2>&1); then
    fail "bob (not in group northfinder) got a survey: $out"
fi
grep -qi 'permission denied' <<<"$out" || fail "bob refused without saying why: $out"
echo "ok: bob (not a member) refused: $(head -1 <<<"$out")"

# ------------------------------------------------------------------ reload good and bad
pid=$(prop MainPID)
t=$(now)
in_ct sed -i 's|^max_dwell_retries = .*|max_dwell_retries = 1|' /etc/northfinder/northfinder.toml
in_ct systemctl reload northfinder || fail "systemctl reload (good config) failed"
wait_log "$t" 'configuration reloaded' 10 || fail "good reload not logged as reloaded"
log_since "$t" | grep -q '203/EXEC' && fail "ExecReload could not be executed (203/EXEC)"
[ "$(prop MainPID)" = "$pid" ] || fail "reload restarted the daemon"
echo "ok: reload of a good config: applied, same process"
t=$(now)
in_ct sed -i 's|^latitude_deg = 60.5|latitude_deg = 95.0|' /etc/northfinder/northfinder.toml
if in_ct systemctl reload northfinder; then reload_rc=0; else reload_rc=$?; fi
wait_log "$t" 'new configuration refused' 10 || fail "bad reload not logged as refused"
[ "$(prop MainPID)" = "$pid" ] && [ "$(prop ActiveState)" = active ] \
    || fail "bad reload took the daemon down"
in_ct sed -i 's|^latitude_deg = 95.0|latitude_deg = 60.5|' /etc/northfinder/northfinder.toml
out=$(ctl survey --wait --label "after bad reload") || fail "survey after a refused reload: $out"
echo "ok: reload of a bad config: refused in the log, old config in force (survey accepted)"
if in_ct grep -q '^ExecReload=/usr/bin/northfinder ctl' /usr/lib/systemd/system/northfinder.service; then
    # A reload over the control socket answers with the refusal: it must fail visibly.
    [ "$reload_rc" != 0 ] || fail "systemctl reload reported success for a refused config"
    echo "ok: systemctl reload of the refused config failed (exit $reload_rc)"
elif [ "$reload_rc" = 0 ]; then
    echo "note: systemctl reload still exits 0 for a refused config (ExecReload only signals);" \
        "a control-socket reload that returns the error is needed for it to fail visibly"
fi

# ------------------------------------------------------------------ watchdog
inv=$(prop InvocationID)
restarts=$(prop NRestarts)
t=$(now)
ctl survey --label "during watchdog watch" >/dev/null || fail "could not queue a survey"
sleep 20
[ "$(prop InvocationID)" = "$inv" ] && [ "$(prop NRestarts)" = "$restarts" ] \
    || fail "watchdog fired on a healthy daemon (NRestarts $(prop NRestarts))"
log_since "$t" | grep -qi 'watchdog timeout' && fail "watchdog timeout logged on a healthy daemon"
echo "ok: watchdog quiet for 20 s = 5 periods of WatchdogSec=4s, a survey included"
t=$(now)
# (The shell's kill: the container, like a minimal Debian, has no procps.)
in_ct sh -c "kill -STOP $(prop MainPID)"
end=$((SECONDS + 30))
while [ "$(prop InvocationID)" = "$inv" ] && [ $SECONDS -lt $end ]; do sleep 0.3; done
[ "$(prop InvocationID)" != "$inv" ] || fail "a frozen (SIGSTOP) daemon was not restarted"
log_since "$t" | grep -qi 'watchdog timeout' || fail "restart not caused by the watchdog"
wait_connected 20 || fail "restarted daemon did not reconnect to the simulator (exclusive open left behind?)"
out=$(ctl survey --wait --label "after watchdog restart") || fail "survey after watchdog restart: $out"
echo "ok: frozen daemon killed by the watchdog and restarted (NRestarts $(prop NRestarts)); it reopened the simulator's port and surveyed"

# ------------------------------------------------------------------ stop during a survey
ctl survey --label "stopped" >/dev/null || fail "could not queue a survey"
end=$((SECONDS + 10))
until ctl status | grep -q '"state":"surveying"'; do
    [ $SECONDS -lt $end ] || fail "survey did not start"
    sleep 0.1
done
in_ct systemctl stop northfinder
last=$(in_ct tail -1 /var/lib/northfinder/journal.jsonl)
grep -q '"status":"aborted"' <<<"$last" && grep -q '"label":"stopped"' <<<"$last" \
    || fail "stop during a survey not journalled as aborted: $last"
echo "ok: systemctl stop during a survey: journalled as aborted"

# ------------------------------------------------------------------ hole index
# The daemon keeps the holes beside the journal (docs/JOURNAL.md, "The hole index"), as its own
# user, as private as the journal; the watchdog restart above read it instead of the journal.
index=/var/lib/northfinder/journal.jsonl.holes.json
[ "$(in_ct stat -c '%U:%G %a' "$index")" = "northfinder:northfinder 640" ] \
    || fail "hole index: $(in_ct stat -c '%U:%G %a' "$index" 2>&1)"
# (Captured first: `grep -q` ending the pipe early would fail it under pipefail.)
unit_log=$(in_ct journalctl -u northfinder --no-pager -o cat)
grep -q "read from the journal's hole index" <<<"$unit_log" || fail "no restart read the hole index"
echo "ok: the hole index beside the journal (northfinder, 0640); restarts read it, not the whole journal"

# ------------------------------------------------------------------ device cgroup
# Enforced: a device node the unit does not list (/dev/fuse's 10:229, which any user may open,
# here group dialout 0660 like a serial port) is refused to the daemon with EPERM, while user
# northfinder opens the same node fine outside the unit.
in_ct sh -c 'mknod -m 0660 /dev/nf-not-allowed c 10 229 && chgrp dialout /dev/nf-not-allowed'
in_ct runuser -u northfinder -- sh -c 'exec 3<>/dev/nf-not-allowed' \
    || fail "user northfinder cannot open 10:229 even outside the unit (the check would prove nothing)"
in_ct sed -i 's|^device = .*|device = "/dev/nf-not-allowed"|' /etc/northfinder/northfinder.toml
t=$(now)
in_ct systemctl start northfinder
wait_log "$t" 'cannot open serial port /dev/nf-not-allowed.*(not permitted|EPERM)' 15 \
    || fail "daemon opened a device its DeviceAllow= does not list: $(log_since "$t" | grep -i 'serial port' | tail -2)"
echo "ok: DeviceAllow enforced: EPERM for an unlisted device inside the unit; the same node opens outside it"
in_ct systemctl stop northfinder
in_ct rm -f /dev/nf-not-allowed
# Hot-plug: start with no /dev/ttyUSB0 (and, on this kernel, no USB-serial driver), then the
# node appears. Admitted by the cgroup, the open reaches the (absent) driver: ENXIO, not EPERM.
in_ct sed -i 's|^device = .*|device = "/dev/ttyUSB0"|' /etc/northfinder/northfinder.toml
hotplug() { # expected-pattern
    in_ct rm -f /dev/ttyUSB0
    local t
    t=$(now)
    in_ct systemctl start northfinder
    sleep 1
    in_ct sh -c 'mknod -m 0660 /dev/ttyUSB0 c 188 0 && chgrp dialout /dev/ttyUSB0'
    wait_log "$t" "cannot open serial port /dev/ttyUSB0.*$1" 15
    local rc=$?
    hotplug_log=$(log_since "$t" | grep 'cannot open serial port' | tail -1)
    in_ct systemctl stop northfinder
    return $rc
}
hotplug '(No such device or address|ENXIO)' \
    || fail "a ttyUSB node appearing after start is not admitted: $hotplug_log"
echo "ok: hot-plug: /dev/ttyUSB0 created after start passes the device cgroup (the driver's ENXIO)"
if ! grep -q ttyUSB /proc/devices; then
    # The control: the old name-based rule really does lock the late device out (EPERM).
    write_dropin "DeviceAllow=
DeviceAllow=char-ttyUSB rw"
    hotplug '(not permitted|EPERM)' \
        || fail "control failed: char-ttyUSB should have refused the late node: $hotplug_log"
    echo "ok: control: the old DeviceAllow=char-ttyUSB refuses the same late node (EPERM)"
fi
in_ct rm -f /dev/ttyUSB0

# ------------------------------------------------------------------ remove, reinstall
in_ct env DEBIAN_FRONTEND=noninteractive apt-get remove -y -q northfinder >"$work/remove.log" 2>&1 \
    || fail "apt-get remove: $(tail -5 "$work/remove.log")"
in_ct test ! -e /usr/bin/northfinder || fail "remove left the binary"
in_ct test -f /etc/northfinder/northfinder.toml && in_ct getent passwd northfinder >/dev/null \
    && in_ct test -s /var/lib/northfinder/journal.jsonl \
    || fail "remove did not keep the config, the user and the survey journal"
in_ct env DEBIAN_FRONTEND=noninteractive apt-get install -y -q "/root/$(basename "$deb")" \
    >"$work/reinstall.log" 2>&1 || fail "reinstall: $(tail -5 "$work/reinstall.log")"
[ "$(prop ActiveState)" = active ] && [ "$(in_ct systemctl is-enabled northfinder)" = enabled ] \
    || fail "reinstall after remove: $(prop ActiveState), $(in_ct systemctl is-enabled northfinder)"
echo "ok: remove kept config, user and journal; the reinstall came back enabled and running"

# ------------------------------------------------------------------ purge
in_ct systemctl stop nf-sim.service
in_ct rm -rf "$dropin"
in_ct systemctl daemon-reload
in_ct env DEBIAN_FRONTEND=noninteractive apt-get purge -y -q northfinder >"$work/purge.log" 2>&1 \
    || fail "apt-get purge: $(tail -5 "$work/purge.log")"
snapshot >"$work/after.txt"
left=$(diff "$work/before.txt" "$work/after.txt" || true)
unexpected=$(grep '^[<>]' <<<"$left" | grep -vE '^> [df] /var/lib/northfinder(/[^ ]*)? root:root [0-9]+$' || true)
[ -z "$unexpected" ] || fail "purge left differences outside the survey journal:
$unexpected"
grep -q '^> d /var/lib/northfinder root:root 700$' <<<"$left" \
    || fail "purge did not keep the survey journal (root's, 0700): $left"
grep -q 'survey journal in /var/lib/northfinder is kept' "$work/purge.log" \
    || fail "purge did not say it kept the journal"
in_ct rm -r /var/lib/northfinder
snapshot >"$work/after-rm.txt"
diff "$work/before.txt" "$work/after-rm.txt" >/dev/null || fail "root differs after purge and rm"
echo "ok: purge left only /var/lib/northfinder (the survey journal, now root:root 0700); after rm -r the root's file list equals the one before install"
say "all checks passed"
