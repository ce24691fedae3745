# Shared by the sim test wrappers: start fringe-trigger-sim on a private socket, stop it, and
# make sure nothing is left behind (hard timeouts everywhere).
BUILD=${BUILD:-build}
SIM=${SIM:-$BUILD/bin/fringe-trigger-sim}
CONF=${CONF:-$BUILD/tests/firmware/fw_conformance}
WORK=$(mktemp -d /tmp/fringe-fwtest.XXXXXX)
SIM_PID=
fails=0

cleanup() {
  if [ -n "$SIM_PID" ] && kill -0 "$SIM_PID" 2>/dev/null; then
    kill -KILL "$SIM_PID" 2>/dev/null
    wait "$SIM_PID" 2>/dev/null
  fi
  rm -rf "$WORK"
}
trap cleanup EXIT

# sim_start NAME OPTIONS...: starts the sim on $WORK/NAME.sock, waits for the socket.
sim_start() {
  local name=$1; shift
  SOCK=$WORK/$name.sock
  "$SIM" --socket "$SOCK" "$@" >"$WORK/$name.log" 2>&1 &
  SIM_PID=$!
  for _ in $(seq 100); do
    [ -S "$SOCK" ] && return 0
    kill -0 "$SIM_PID" 2>/dev/null || break
    sleep 0.05
  done
  echo "FAIL $name: the sim did not start:"; cat "$WORK/$name.log"
  fails=$((fails + 1))
  return 1
}

# sim_stop NAME [SIGNAL]: stops the sim, expects exit 0 and the socket removed.
sim_stop() {
  local name=$1 sig=${2:-TERM}
  kill -"$sig" "$SIM_PID" 2>/dev/null
  local rc=0
  for _ in $(seq 100); do
    kill -0 "$SIM_PID" 2>/dev/null || break
    sleep 0.05
  done
  if kill -0 "$SIM_PID" 2>/dev/null; then
    echo "FAIL $name: the sim ignored SIG$sig"; kill -KILL "$SIM_PID"; fails=$((fails + 1))
  fi
  wait "$SIM_PID"; rc=$?
  SIM_PID=
  if [ $rc -ne 0 ]; then
    echo "FAIL $name: the sim exited with $rc after SIG$sig:"; cat "$WORK/$name.log"
    fails=$((fails + 1))
  fi
  if [ -e "$SOCK" ]; then
    echo "FAIL $name: socket $SOCK left behind"; fails=$((fails + 1))
  fi
}

# run_case NAME SCENARIO SIM-OPTIONS...: one conformance scenario on a fresh sim.
run_case() {
  local name=$1 scenario=$2; shift 2
  sim_start "$name" "$@" || return
  if timeout --kill-after=5 120 "$CONF" --connect "$SOCK" --target sim --scenario "$scenario"; then
    echo "ok   $name"
  else
    echo "FAIL $name (fw_conformance --scenario $scenario, sim $*); sim log:"
    tail -20 "$WORK/$name.log"
    fails=$((fails + 1))
  fi
  sim_stop "$name"
}
