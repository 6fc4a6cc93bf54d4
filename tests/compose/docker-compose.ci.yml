# CI/test override (tests/conftest.py ComposeStack) for machines without registry access:
# - Prometheus and Alertmanager built from Debian's packages on the local base image (users run the prom/ images);
# - Grafana left out (its image cannot be pulled; its provisioning is validated statically);
# - the sim's gRPC published on an ephemeral loopback port, for the tests' Reset and ground truth only.
services:
  sim:
    ports: ["${CEREBRA_SIM_PUBLISH:-127.0.0.1::50051}"]
  prometheus:
    image: cerebra-ci/prometheus:latest
    build:
      context: .
      dockerfile: deploy/prometheus/Dockerfile
      args:
        BASE_IMAGE: ${CEREBRA_BASE_IMAGE:-debian:bookworm-slim}
    # Debian's binary has no console templates; same flags otherwise.
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.path=/prometheus
      - --web.enable-lifecycle
  alertmanager:
    image: cerebra-ci/alertmanager:latest
    build:
      context: .
      dockerfile: deploy/alertmanager/Dockerfile
      args:
        BASE_IMAGE: ${CEREBRA_BASE_IMAGE:-debian:bookworm-slim}
  grafana:
    profiles: ["grafana"]
