# One image recipe for every cerebra service. Build from the repo root:
#   docker build --build-arg SERVICE=sim -t cerebra/sim .          (sim | brain | cerebellum | gateway)
#   (the sim image serves both robots: the mobile base and, with robosuite, the Panda arm)
#   docker build --build-arg SERVICE=brain --build-arg EXTRAS="model lerobot" -t cerebra/brain-full .
# docker compose passes these for you (docker-compose.yml; the full brain: docker-compose.gpu.yml).
# Build arguments:
#   BASE_IMAGE       any Debian-based Python 3.12 image (default: the official one; compose: $CEREBRA_BASE_IMAGE)
#   SERVICE          which service the image runs (required)
#   EXTRAS           optional-dependency groups of the service's pyproject to add (the brain's full variant:
#                    "model lerobot", with ffmpeg); empty for the light images
#   TORCH_INDEX_URL  e.g. https://download.pytorch.org/whl/cpu for a CPU-only torch in the full variant
#   EXTRA_CA_CERTS   PEM text of extra CA certificates, for builds behind a TLS-intercepting proxy
# One linear chain of steps (no unused stages), so the classic builder and BuildKit build the same thing and
# every image shares the layers before `ARG SERVICE`.
ARG BASE_IMAGE=python:3.12-slim
FROM ${BASE_IMAGE}
ARG EXTRA_CA_CERTS=""
ENV PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_CERT=/etc/ssl/certs/ca-certificates.crt VIRTUAL_ENV=/opt/venv PATH=/opt/venv/bin:$PATH
RUN if [ -n "$EXTRA_CA_CERTS" ]; then \
      printf '%s\n' "$EXTRA_CA_CERTS" > /usr/local/share/ca-certificates/cerebra-extra-ca.crt && update-ca-certificates; \
    fi
# cerebra-entrypoint: Docker secrets -> env. cerebra-healthcheck: the HTTP probe (no Python start per probe).
COPY deploy/docker/cerebra-entrypoint deploy/docker/cerebra-healthcheck /usr/local/bin/
RUN chmod 755 /usr/local/bin/cerebra-entrypoint /usr/local/bin/cerebra-healthcheck \
 && useradd --create-home --uid 10001 --user-group cerebra \
 && install -d -o cerebra -g cerebra -m 755 /run/cerebra-alerts \
 && python -m venv /opt/venv
WORKDIR /app

# What differs between the services: the health probe and the system packages
# (the sim renders MuJoCo headless: EGL + Mesa llvmpipe, no GPU needed).
ARG SERVICE
RUN case "$SERVICE" in \
      sim) probe="9101 /readyz"; pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0" ;; \
      brain) probe="8000 /health"; pkgs="" ;; \
      cerebellum) probe="9102 /readyz"; pkgs="" ;; \
      gateway) probe="8080 /health"; pkgs="" ;; \
      *) echo "build argument SERVICE must be sim, brain, cerebellum or gateway (got '$SERVICE')" >&2; exit 1 ;; \
    esac \
 && mkdir -p /etc/cerebra && echo "$probe" > /etc/cerebra/probe \
 && if [ -n "$pkgs" ]; then \
      apt-get update && apt-get install -y --no-install-recommends $pkgs && rm -rf /var/lib/apt/lists/*; \
    fi

# Dependencies first (cached until a pyproject or constraints.txt changes), code second.
COPY constraints.txt ./
COPY services/common/pyproject.toml services/common/
COPY services/${SERVICE}/pyproject.toml services/${SERVICE}/
RUN python -c "import sys, tomllib; [print(d) for f in sys.argv[1:] for d in tomllib.load(open(f, 'rb'))['project']['dependencies'] if not d.startswith('cerebra-')]" \
      services/common/pyproject.toml services/${SERVICE}/pyproject.toml > /tmp/requirements.txt \
 && pip install -c constraints.txt setuptools wheel -r /tmp/requirements.txt
# The sim also serves the robosuite Panda arm (scenarios lift, stack, pick_place_can): its `arm` extra, then
# robosuite itself without its dependencies (its pins, mink==0.0.5 -> numpy < 2, cannot resolve beside the
# repo's; the env code never imports mink, opencv-python or pynput), as the Makefile does. robosuite's env code
# also imports Pillow and termcolor at run time. opencv-python must never sit beside opencv-python-headless
# (removing one deletes cv2 and `pip check` does not notice): the build fails if it got in.
RUN if [ "$SERVICE" = sim ]; then \
      python -c "import sys, tomllib; [print(d) for d in tomllib.load(open(sys.argv[1], 'rb'))['project']['optional-dependencies']['arm']]" \
           services/sim/pyproject.toml > /tmp/requirements-arm.txt \
      && pip install -c constraints.txt -r /tmp/requirements-arm.txt pillow termcolor \
      && pip install -c constraints.txt --no-deps robosuite \
      && if pip show opencv-python >/dev/null 2>&1; then echo "opencv-python beside opencv-python-headless" >&2; exit 1; fi; \
    fi
ARG EXTRAS=""
ARG TORCH_INDEX_URL=""
RUN if [ -n "$EXTRAS" ]; then \
      apt-get update && apt-get install -y --no-install-recommends ffmpeg && rm -rf /var/lib/apt/lists/* \
      && python -c "import sys, tomllib; o = tomllib.load(open(sys.argv[1], 'rb'))['project']['optional-dependencies']; [print(d) for k in sys.argv[2:] for d in o[k]]" \
           services/${SERVICE}/pyproject.toml $EXTRAS > /tmp/requirements-extras.txt \
      && pip install -c constraints.txt ${TORCH_INDEX_URL:+--extra-index-url "$TORCH_INDEX_URL"} -r /tmp/requirements-extras.txt; \
    fi
COPY services/common services/common
COPY services/${SERVICE} services/${SERVICE}
RUN pip install --no-deps --no-build-isolation services/common services/${SERVICE} && rm -rf services \
 && ln -s /opt/venv/bin/cerebra-${SERVICE} /usr/local/bin/cerebra-service
# The arm's controller math (robosuite) is numba-compiled on first use, about a minute on a busy CPU: a fresh
# container's first steps (and a Reset waiting behind them) took that long. Compile it here into a cache the
# service user may use: numba ignores a cache directory it cannot write (robosuite's own __pycache__ is root's).
ENV NUMBA_CACHE_DIR=/opt/numba-cache
RUN if [ "$SERVICE" = sim ]; then \
      mkdir -p "$NUMBA_CACHE_DIR" \
      && { MUJOCO_GL=egl python -c "import numpy as np; from cerebra.sim.arm.env import ArmEnv; e = ArmEnv('lift', 16, 16); e.reset(0); e.step(np.zeros(7)); e.close()" \
             > /tmp/arm-warmup.log 2>&1 || { tail -n 40 /tmp/arm-warmup.log >&2; exit 1; }; } \
      && rm -f /tmp/arm-warmup.log && chown -R cerebra:cerebra "$NUMBA_CACHE_DIR"; \
    fi

# Ports: sim gRPC 50051 + metrics 9101, brain 8000, cerebellum gRPC 50052 + metrics 9102, gateway 8080.
ENV CEREBRA_SERVICE=${SERVICE} HF_HOME=/home/cerebra/.cache/huggingface
USER cerebra
HEALTHCHECK --interval=5s --timeout=5s --start-period=180s --retries=5 CMD ["cerebra-healthcheck"]
ENTRYPOINT ["/usr/local/bin/cerebra-entrypoint", "cerebra-service"]
