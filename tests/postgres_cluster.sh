#!/usr/bin/env bash
# A throw-away PostgreSQL cluster for the server tests (tests/serve/test_serve*.py), on 127.0.0.1 and a free port.
#   url=$(bash tests/postgres_cluster.sh start DIR)   # initdb + pg_ctl start as a non-root user; prints the URL
#   bash tests/postgres_cluster.sh stop DIR           # pg_ctl stop (the postmaster's PID in DIR/data)
# Debian's `postgresql` package puts the binaries in /usr/lib/postgresql/*/bin. As root the cluster runs
# as `nobody` (initdb refuses root); DIR must be a fresh folder.
set -euo pipefail
action="$1"
dir="$2"
bin="$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)"
if [ -z "$bin" ]; then
  echo "postgresql is not installed (Debian: apt-get install postgresql)" >&2
  exit 1
fi
as_user=()
owner="$(id -un)"
if [ "$(id -u)" = "0" ]; then
  owner=nobody
  as_user=(runuser -u nobody --)
fi
case "$action" in
  start)
    mkdir -p "$dir"
    chown "$owner" "$dir"
    chmod 700 "$dir"
    port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
    "${as_user[@]}" "$bin/initdb" -D "$dir/data" -U llmrg --auth=trust -E UTF8 >"$dir/initdb.log" 2>&1
    "${as_user[@]}" "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w \
      -o "-c listen_addresses=127.0.0.1 -p $port -k $dir -c fsync=off -c max_connections=200" start >/dev/null
    echo "postgresql://llmrg@127.0.0.1:$port/postgres"
    ;;
  stop)
    "${as_user[@]}" "$bin/pg_ctl" -D "$dir/data" -m fast -w stop >/dev/null
    ;;
  *)
    echo "usage: $0 start|stop DIR" >&2
    exit 2
    ;;
esac
