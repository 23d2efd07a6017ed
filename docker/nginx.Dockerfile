# Load balancer of the `scale` profile: Debian's nginx on the same base image as the service
# (docker/Dockerfile), so that it builds where no registry is reachable, with
# docker/nginx.conf baked in, started by nginx-entrypoint.sh. Non-root, read-only root friendly: everything it writes lives
# under /tmp (the pid file, the temporary files of buffered bodies); logs go to stdout and
# stderr.
#
#   podman build -f docker/nginx.Dockerfile --build-arg BASE=localhost/debian-py:bookworm \
#       -t localhost/hairnet-lb docker/          (the context is docker/, not the repo root)
ARG BASE=python:3.11-slim
FROM ${BASE}
# Check-Valid-Until=false: a mirror that serves a dated snapshot of Debian still works
RUN apt-get -o Acquire::Check-Valid-Until=false update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nginx \
        >/dev/null \
 && rm -rf /var/lib/apt/lists/* /etc/nginx/sites-enabled/* \
 && nginx -v
COPY nginx.conf /etc/nginx/hairnet.conf
COPY nginx-entrypoint.sh /usr/local/bin/hairnet-lb
USER www-data
EXPOSE 8080
# SIGQUIT: graceful shutdown, requests in flight are finished (SIGTERM would cut them)
STOPSIGNAL SIGQUIT
HEALTHCHECK --interval=10s --timeout=3s --start-period=10s --retries=3 \
    CMD ["python3", "-c", "import sys, urllib.request as u; sys.exit(0 if u.urlopen('http://127.0.0.1:8080/lb-healthz', timeout=2).status == 200 else 1)"]
# nginx, reloaded when the replicas' addresses change (nginx-entrypoint.sh)
CMD ["/usr/local/bin/hairnet-lb"]
