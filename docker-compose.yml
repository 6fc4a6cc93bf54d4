# The whole cerebra stack in containers:  docker compose up --build
# Then:  curl -X POST localhost:8080/instruction -H 'content-type: application/json' -d '{"text": "go to the white cylinder"}'
# Grafana http://localhost:3000 (admin / $GRAFANA_ADMIN_PASSWORD: required, Grafana does not start without it
# or the grafana_admin_password secret), Prometheus http://localhost:9090, firing alerts at the gateway's
# GET /alerts (Prometheus -> Alertmanager -> gateway webhook with its own credential; deploy/README.md).
# Only the gateway, Prometheus and Grafana publish ports, on 127.0.0.1 by default; sim, brain, cerebellum and
# Alertmanager stay on the internal network. To expose the stack: README "Exposing the stack safely" (the
# gateway then refuses to start without GATEWAY_TOKEN, unless GATEWAY_ALLOW_NO_TOKEN=true). Restarts: a service that dies is restarted; one you stop or kill stays down (deploy/README.md).
# Overrides: docker-compose.gpu.yml (brain on an NVIDIA GPU, full image), docker-compose.llm.yml (brain on
# Ollama or an OpenAI-compatible server), docker-compose.secrets.yml (Docker secrets instead of env),
# docker-compose.arm.yml (the robosuite Panda arm instead of the mobile base).
#
# Every image is built from the one ./Dockerfile (build argument SERVICE picks the service). Build arguments
# for every image (env): CEREBRA_BASE_IMAGE (default python:3.12-slim) and EXTRA_CA_CERTS (PEM text, for
# builds behind a TLS-intercepting proxy).

x-build-args: &build-args
  BASE_IMAGE: ${CEREBRA_BASE_IMAGE:-python:3.12-slim}
  EXTRA_CA_CERTS: ${EXTRA_CA_CERTS:-}

x-service: &service
  init: true
  restart: unless-stopped
  stop_grace_period: 10s
  networks: [cerebra]
  logging:
    driver: json-file
    options: {max-size: "10m", max-file: "3"}

services:
  sim:
    <<: *service
    image: cerebra/sim:${CEREBRA_TAG:-latest}
    build: {context: ., args: {<<: *build-args, SERVICE: sim}}
    environment:
      SIM_GRPC_PORT: "50051"
      SIM_METRICS_PORT: "9101"
      SIM_CLOCK: ${SIM_CLOCK:-realtime}
      SIM_SCENARIO: ${SIM_SCENARIO:-stage1}
      SIM_SEED: ${SIM_SEED:-0}
      MUJOCO_GL: egl
    healthcheck:
      test: ["CMD", "cerebra-healthcheck", "9101", "/readyz"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 180s  # failures only count after it; success ends it at once

  brain:
    <<: *service
    image: cerebra/brain:${CEREBRA_TAG:-latest}
    build: {context: ., args: {<<: *build-args, SERVICE: brain}}
    environment:
      BRAIN_PORT: "8000"
      VLA_BACKEND: ${VLA_BACKEND:-nav}
    healthcheck:
      test: ["CMD", "cerebra-healthcheck", "8000", "/health"]  # 503 until the backend is ready
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 180s  # failures only count after it; success ends it at once

  cerebellum:
    <<: *service
    image: cerebra/cerebellum:${CEREBRA_TAG:-latest}
    build: {context: ., args: {<<: *build-args, SERVICE: cerebellum}}
    environment:
      CEREBELLUM_GRPC_PORT: "50052"
      CEREBELLUM_METRICS_PORT: "9102"
      CEREBELLUM_SIM_ADDR: sim:50051
      CEREBELLUM_BRAIN_URL: http://brain:8000
      CEREBELLUM_BRAIN_HZ: ${CEREBELLUM_BRAIN_HZ:-0.2}
      # Kept in the container across its restarts: a task running at a crash ends interrupted, never lost.
      CEREBELLUM_TASK_STATE_FILE: /tmp/cerebra-tasks.json
    depends_on:
      sim: {condition: service_healthy}
      brain: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "cerebra-healthcheck", "9102", "/readyz"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 180s  # failures only count after it; success ends it at once

  gateway:
    <<: *service
    image: cerebra/gateway:${CEREBRA_TAG:-latest}
    build: {context: ., args: {<<: *build-args, SERVICE: gateway}}
    environment:
      GATEWAY_PORT: "8080"
      GATEWAY_CEREBELLUM_ADDR: cerebellum:50052
      GATEWAY_SIM_ADDR: sim:50051
      GATEWAY_TOKEN: ${GATEWAY_TOKEN:-}
      GATEWAY_TOKEN_READS: ${GATEWAY_TOKEN_READS:-false}
      # Where the port below is published: beyond loopback the gateway needs GATEWAY_TOKEN (or the opt-out).
      GATEWAY_PUBLISHED: ${CEREBRA_GATEWAY_PUBLISH:-127.0.0.1:8080:8080}
      GATEWAY_ALLOW_NO_TOKEN: ${GATEWAY_ALLOW_NO_TOKEN:-false}
      # The alert webhook's own credential: GATEWAY_ALERTS_TOKEN, else a random one the gateway writes to the
      # shared volume for Alertmanager (deploy/alertmanager/start.sh).
      GATEWAY_ALERTS_TOKEN: ${GATEWAY_ALERTS_TOKEN:-}
      GATEWAY_ALERTS_TOKEN_FILE: /run/cerebra-alerts/token
    volumes:
      - alerts-credential:/run/cerebra-alerts
    ports: ["${CEREBRA_GATEWAY_PUBLISH:-127.0.0.1:8080:8080}"]
    depends_on:
      cerebellum: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "cerebra-healthcheck", "8080", "/health"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 180s  # failures only count after it; success ends it at once

  prometheus:
    <<: *service
    image: prom/prometheus:v2.53.2
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.path=/prometheus
      - --storage.tsdb.retention.time=${PROMETHEUS_RETENTION:-7d}
      - --web.enable-lifecycle
    volumes:
      - ./deploy/prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - ./deploy/prometheus/rules:/etc/prometheus/rules:ro
      - prometheus-data:/prometheus
    ports: ["${CEREBRA_PROMETHEUS_PUBLISH:-127.0.0.1:9090:9090}"]
    depends_on:
      gateway: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:9090/-/ready"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 180s  # failures only count after it; success ends it at once

  alertmanager:
    <<: *service
    image: prom/alertmanager:v0.27.0
    # start.sh writes the webhook's credential (GATEWAY_ALERTS_TOKEN, its Docker secret, or the one the gateway
    # generated in the shared volume) where alertmanager.yml reads it, then runs Alertmanager.
    entrypoint: ["/bin/sh", "/etc/alertmanager/start.sh"]
    command:
      - --config.file=/etc/alertmanager/alertmanager.yml
      - --storage.path=/alertmanager
      - --cluster.listen-address=  # one instance: no gossip cluster
    environment:
      GATEWAY_ALERTS_TOKEN: ${GATEWAY_ALERTS_TOKEN:-}
    volumes:
      - ./deploy/alertmanager:/etc/alertmanager:ro
      - alertmanager-data:/alertmanager
      - alerts-credential:/run/cerebra-alerts:ro
    depends_on:
      gateway: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:9093/-/ready"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 180s  # failures only count after it; success ends it at once

  grafana:
    <<: *service
    image: grafana/grafana:11.2.0
    # start.sh refuses to start Grafana without an admin password (env or the grafana_admin_password secret).
    entrypoint: ["/bin/sh", "/etc/grafana/start.sh"]
    environment:
      GF_SECURITY_ADMIN_USER: ${GRAFANA_ADMIN_USER:-admin}
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:-}
      GF_USERS_ALLOW_SIGN_UP: "false"
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /etc/grafana/dashboards/cerebra.json
    volumes:
      - ./deploy/grafana/provisioning:/etc/grafana/provisioning:ro
      - ./deploy/grafana/dashboards:/etc/grafana/dashboards:ro
      - ./deploy/grafana/start.sh:/etc/grafana/start.sh:ro
      - grafana-data:/var/lib/grafana
    ports: ["${CEREBRA_GRAFANA_PUBLISH:-127.0.0.1:3000:3000}"]
    depends_on:
      prometheus: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:3000/api/health"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 180s  # failures only count after it; success ends it at once

networks:
  cerebra: {}

volumes:
  prometheus-data: {}
  alertmanager-data: {}
  grafana-data: {}
  alerts-credential: {}
