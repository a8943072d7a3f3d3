# syntax=docker/dockerfile:1
# FlexiStickers server image (deploy/README.md). From the repository root:
#   docker build -f deploy/Dockerfile -t flexistickers:0.1.0 .
#   docker run -d --name flexistickers -p 8080:8080 -v flexistickers-data:/var/lib/flexistickers \
#     --stop-timeout 30 flexistickers:0.1.0
# Configuration: the FLEXI_* environment variables, one per `flexistickers serve` flag (-e NAME=VALUE).

# ---- Build: the README's own scripts on Debian 12 ------------------------------------------------
FROM debian:12 AS build
WORKDIR /src
# The packages first, in a layer of their own that source changes do not invalidate.
COPY tools/install_deps.sh tools/node20.sh tools/
RUN bash tools/install_deps.sh
COPY . .
# install_deps.sh (nothing left to install), the web editor (npm ci + build), the Release build
# without tests and benchmarks, and the Debian package: build/flexistickers_<version>_<arch>.deb.
RUN bash tools/package.sh

# ---- Runtime: the .deb on a slim Debian 12 -------------------------------------------------------
FROM debian:12-slim AS runtime
# apt resolves the package's Depends (from its shared libraries) and, unless this is set to
# --no-install-recommends, its Recommends: Mesa's EGL driver and llvmpipe, so that the `auto`
# renderer paints with EGL. Without them `auto` paints on the CPU backend (a smaller image).
ARG APT_INSTALL_OPTIONS=""
COPY --from=build /src/build/flexistickers_*.deb /tmp/
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q ${APT_INSTALL_OPTIONS} /tmp/flexistickers_*.deb \
 && rm -rf /var/lib/apt/lists/* /tmp/flexistickers_*.deb \
 && groupadd --system --gid 10001 flexistickers \
 && useradd --system --uid 10001 --gid 10001 --home-dir /var/lib/flexistickers --no-create-home \
      --shell /usr/sbin/nologin flexistickers \
 && install -d -o 10001 -g 10001 -m 0750 /var/lib/flexistickers
COPY --chmod=0755 deploy/healthcheck.sh /usr/local/bin/flexistickers-healthcheck

# Listen on every interface of the container; the store lives in the volume.
ENV FLEXI_HOST=0.0.0.0 \
    FLEXI_PORT=8080 \
    FLEXI_DATA=/var/lib/flexistickers \
    XDG_CACHE_HOME=/tmp/.cache
VOLUME ["/var/lib/flexistickers"]
WORKDIR /var/lib/flexistickers
EXPOSE 8080/tcp
USER 10001:10001
# /healthz is answered by the transport's I/O thread (alive even when every worker is busy). The
# first start on an empty store paints the demo session before it listens: the start period.
HEALTHCHECK --interval=30s --timeout=6s --start-period=120s --retries=3 \
  CMD ["/usr/local/bin/flexistickers-healthcheck", "/healthz"]
# SIGTERM drains (in-flight answers written, WebSockets closed 1001, up to 10 s): give `docker stop`
# more than its default 10 s (--stop-timeout 30 / stop_grace_period: 30s).
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/bin/flexistickers"]
CMD ["serve"]
