# cerebra-gateway image. Build from the repo root:  docker build -f services/gateway/Dockerfile .
# BASE_IMAGE: any Debian-based Python 3.12 image (default: the official one).
# EXTRA_CA_CERTS: PEM text of extra CA certificates, for builds behind a TLS-intercepting proxy.
ARG BASE_IMAGE=python:3.12-slim
FROM ${BASE_IMAGE} AS base
ARG EXTRA_CA_CERTS=""
ENV PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_CERT=/etc/ssl/certs/ca-certificates.crt VIRTUAL_ENV=/opt/venv PATH=/opt/venv/bin:$PATH
RUN if [ -n "$EXTRA_CA_CERTS" ]; then \
      printf '%s\n' "$EXTRA_CA_CERTS" > /usr/local/share/ca-certificates/cerebra-extra-ca.crt && update-ca-certificates; \
    fi
# Docker secrets -> env: /run/secrets/<name> becomes $NAME (upper case) unless that is already set.
RUN printf '%s\n' '#!/bin/sh' \
      'for f in /run/secrets/*; do [ -f "$f" ] || continue; n=$(basename "$f" | tr a-z- A-Z_);' \
      '  eval "v=\${$n:-}"; [ -n "$v" ] || export "$n=$(cat "$f")"; done' \
      'exec "$@"' > /usr/local/bin/cerebra-entrypoint && chmod 755 /usr/local/bin/cerebra-entrypoint \
 && useradd --create-home --uid 10001 --user-group cerebra \
 && python -m venv /opt/venv
WORKDIR /app

# Dependencies first (cached until a pyproject or constraints.txt changes), code second.
COPY constraints.txt ./
COPY services/common/pyproject.toml services/common/
COPY services/gateway/pyproject.toml services/gateway/
RUN python -c "import sys, tomllib; [print(d) for f in sys.argv[1:] for d in tomllib.load(open(f, 'rb'))['project']['dependencies'] if not d.startswith('cerebra-')]" \
      services/common/pyproject.toml services/gateway/pyproject.toml > /tmp/requirements.txt \
 && pip install -c constraints.txt setuptools wheel -r /tmp/requirements.txt
COPY services/common services/common
COPY services/gateway services/gateway
RUN pip install --no-deps --no-build-isolation services/common services/gateway && rm -rf services
# Healthcheck without starting Python per probe (cheap on a loaded host): cerebra-healthcheck PORT PATH.
RUN printf '%s\n' '#!/bin/bash' \
      'exec 3<>"/dev/tcp/127.0.0.1/$1" || exit 1' \
      'printf "GET %s HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n" "$2" >&3' \
      'read -r -t 4 _ code _ <&3 && [ "$code" = 200 ]' > /usr/local/bin/cerebra-healthcheck \
 && chmod 755 /usr/local/bin/cerebra-healthcheck
EXPOSE 8080
USER cerebra
HEALTHCHECK --interval=5s --timeout=5s --start-period=180s --retries=5 \
  CMD ["cerebra-healthcheck", "8080", "/health"]
ENTRYPOINT ["/usr/local/bin/cerebra-entrypoint", "cerebra-gateway"]
