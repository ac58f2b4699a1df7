# What tests/live/run.sh and scripts/bench-live.sh share; sourced by both.

# Prints the ws:// address that `helictl fly --live` writes to its stderr, read from the file
# $1 as the flight starts (up to 10 s); prints nothing if the address never comes.
live_url() {
  local url=""
  for _ in $(seq 100); do
    url="$(grep -os 'ws://[0-9.:]* (' "$1" | sed 's/ ($//' || true)"
    [ -n "$url" ] && break
    sleep 0.1
  done
  echo "$url"
}
