# The fake server beside your agent. Nothing here downloads or builds agent code: bring your
# own agent image (AGENT_IMAGE) or mount a binary you built (AGENT_DIR) into a base image.
#
#   AGENT_IMAGE=my-team:latest docker compose -f docker/compose.yaml up
#   docker compose -f docker/compose.yaml exec fakeserver fakeserver feed /data/seq.jsonl --wait
#   fakeserver feed --inline seq.jsonl --wait     # from the host: the daemon cannot read its files
services:
  fakeserver:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      target: daemon        # the daemon alone (docs/docker.md); full: the whole package
    # inside its own network the daemon listens on the container's interfaces; the ports are
    # published on the host's loopback only (below)
    command: ["--host", "0.0.0.0", "--control-host", "0.0.0.0", "--log-format", "json",
              "server::synch_mode=false"]
    volumes:
      # sequences to feed, and cases.jsonl; the daemon runs as uid 10001, so the host folder
      # must be writable by it: mkdir -p docker/data && sudo chown 10001 docker/data
      - ./data:/data
    ports:
      - "127.0.0.1:6000:6000/udp"
      - "127.0.0.1:6010:6010"

  agent:
    image: ${AGENT_IMAGE:-debian:bookworm-slim}
    depends_on:
      fakeserver:
        condition: service_healthy
    network_mode: "service:fakeserver"   # the agent reaches the server at 127.0.0.1:6000
    volumes:
      - ${AGENT_DIR:-./agent}:/agent:ro
    working_dir: /agent
    # e.g. a helios-base build: ./sample_player -h 127.0.0.1 -p 6000 -t HELIOS_base
    command: ${AGENT_COMMAND:-sh -c "echo set AGENT_IMAGE or AGENT_DIR and AGENT_COMMAND; sleep infinity"}
