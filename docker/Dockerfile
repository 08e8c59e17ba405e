# The fake rcssserver as an image: the daemon only, no agent code.
#   docker build -f docker/Dockerfile -t rcss-fakeserver .
#   docker run --rm -p 6000:6000/udp -p 6010:6010 rcss-fakeserver
FROM python:3.11-slim

WORKDIR /opt/rcss-fakeserver
COPY pyproject.toml README.md ./
COPY fakeserver ./fakeserver
COPY sequences ./sequences
COPY expert_adapters ./expert_adapters
RUN pip install --no-cache-dir . \
    && useradd --create-home --uid 10001 fakeserver \
    && mkdir -p /data && chown fakeserver /data

USER fakeserver
WORKDIR /data
# Inside a container the daemon must listen on all interfaces for the published ports;
# publish them on the host's loopback only (see compose.yaml).
EXPOSE 6000/udp 6010/tcp
HEALTHCHECK --interval=10s --timeout=5s --start-period=5s --retries=3 \
    CMD ["fakeserver", "status", "--control-host", "127.0.0.1", "--control-port", "6010"]
ENTRYPOINT ["fakeserver", "serve", "--host", "0.0.0.0", "--control-host", "0.0.0.0", "--case-log", "/data/cases.jsonl"]
CMD ["--log-format", "json"]
