# The fake rcssserver as an image: the package (daemon, CLI, stub agents), no agent code.
#
#   docker build -f docker/Dockerfile -t rcss-fakeserver .                    # the daemon
#   docker build -f docker/Dockerfile --target full -t rcss-fakeserver:full .  # everything
#   docker run --rm -p 127.0.0.1:6000:6000/udp -p 127.0.0.1:6010:6010 rcss-fakeserver
#
# Two images from one file (docs/docker.md): the default, `daemon`, holds what `fakeserver
# serve`, `feed`, `status` and the stub agents load (no scipy, no pyarrow: a third of the
# size); `full` holds the whole package, for campaigns (`experiment`, `acquire`, `run`, case
# bases). Podman works the same (`podman build --format docker` keeps the HEALTHCHECK).
# Build arguments:
#   BASE        the base image, any Debian-like image with Python 3.11+ and useradd
#               (default: the official python:3.11-slim)
#   WHEELHOUSE  a folder in the build context holding wheels of the dependencies, pip and
#               setuptools (`pip wheel . pip setuptools -w docker/wheelhouse`): when it has
#               any, the install reads them only and needs no network; the default folder is
#               empty, and the install reads PyPI.
#   EXTRAS      the package's extras for the whole image, e.g. "plot" for the reports'
#               pictures (default none: matplotlib is 100 MB)
ARG BASE=python:3.11-slim

ARG WHEELHOUSE=docker/wheelhouse

FROM ${BASE} AS sources
ARG WHEELHOUSE
COPY ${WHEELHOUSE} /wheels
COPY docker/install-venv.sh /usr/local/bin/
COPY pyproject.toml README.md /src/
COPY fakeserver /src/fakeserver
COPY sequences /src/sequences
COPY expert_adapters /src/expert_adapters

# what `fakeserver serve`, `feed`, `status` and the stub agents load: the package's
# dependencies but scipy and pyarrow (tests/test_docker.py keeps this list so)
FROM sources AS build-daemon
ARG DAEMON_DEPS="trio>=0.25 numpy>=1.26 attrs>=23.1 structlog>=24.1 rich>=13 orjson>=3.10"
RUN install-venv.sh /opt/venv $DAEMON_DEPS && install-venv.sh /opt/venv --no-deps /src

FROM sources AS build-full
ARG EXTRAS=
RUN install-venv.sh /opt/venv "/src${EXTRAS:+[$EXTRAS]}"

FROM ${BASE} AS runtime
RUN useradd --create-home --uid 10001 fakeserver \
    && mkdir -p /data && chown fakeserver /data
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1
USER fakeserver
WORKDIR /data
# The case log goes to /data (mount a volume there). Inside a container with its own network
# the daemon listens on all of the container's interfaces, for the published ports: publish
# them on the host's loopback only (compose.yaml). With --network host, give
# `--host 127.0.0.1 --control-host 127.0.0.1 --log-format json` instead (arguments replace CMD).
EXPOSE 6000/udp 6010/tcp
HEALTHCHECK --interval=10s --timeout=5s --start-period=5s --retries=3 \
    CMD ["fakeserver", "status", "--control-host", "127.0.0.1", "--control-port", "6010"]
# SIGTERM stops it cleanly: running sequences end incomplete in the case log, which is closed.
STOPSIGNAL SIGTERM
ENTRYPOINT ["fakeserver", "serve", "--case-log", "/data/cases.jsonl"]
CMD ["--host", "0.0.0.0", "--control-host", "0.0.0.0", "--log-format", "json"]

# the whole package, for campaigns: docker build --target full
FROM runtime AS full
COPY --from=build-full /opt/venv /opt/venv

# the default image (the last stage): the daemon
FROM runtime AS daemon
COPY --from=build-daemon /opt/venv /opt/venv
