#!/bin/sh
# The load balancer's start (docker/nginx.Dockerfile): wait until every replica name
# resolves (nginx refuses to start on one that does not), start nginx, then look the names
# up again every 5 s and reload nginx (graceful: requests in flight finish) when the set of
# addresses changes: nginx resolves upstream names only when it reads its configuration,
# and a replica that is stopped and started again may come back at another address.
# SIGQUIT / SIGTERM stop nginx gracefully.
set -u
NAMES=${HAIRNET_LB_UPSTREAMS:-hairnet hairnet-replica}
resolve() {
    for name in $NAMES; do getent ahostsv4 "$name" | awk '{print $1}'; done | sort -u | xargs
}
all_resolve() {
    for name in $NAMES; do getent ahostsv4 "$name" >/dev/null || return 1; done
}
until all_resolve; do echo "waiting for $NAMES to resolve" >&2; sleep 1; done
nginx -p /tmp/ -c /etc/nginx/hairnet.conf -e stderr -g 'daemon off;' &
pid=$!
trap 'kill -QUIT "$pid" 2>/dev/null' QUIT TERM INT
last=$(resolve)
echo "replicas: $last" >&2
while kill -0 "$pid" 2>/dev/null; do
    sleep 5 &
    wait $! 2>/dev/null
    now=$(resolve)
    if [ -n "$now" ] && [ "$now" != "$last" ] && all_resolve; then
        echo "replicas now: $now (were: $last): reloading nginx" >&2
        kill -HUP "$pid" 2>/dev/null
        last=$now
    fi
done
wait "$pid"
