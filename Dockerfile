# vergecal service image: the dashboard and API on the simulated rig by default (docs/deploy.md).
#   docker compose up --build          (docker-compose.yml: ports, the data volume, hardware)
# Two stages: Node builds the dashboard (what `make frontend` does), then a slim Debian 12 image
# with Python 3.11 runs `vergecal serve` as a non-root user. Nothing for the firmware is here:
# flashing the Nano and its simavr tests stay on a development machine (docs/firmware.md).

# --- the dashboard: npm ci, vite build, Swagger UI's files for the offline /docs page ---
# Node >= 20.19: vite 8 (frontend/package.json "engines", the Makefile's check)
FROM node:20.20-bookworm-slim AS frontend
WORKDIR /src/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund --loglevel=error
COPY frontend/index.html frontend/vite.config.ts frontend/tsconfig.json ./
COPY frontend/scripts scripts
COPY frontend/src src
RUN npx vite build --logLevel warn && node scripts/copy-swagger.mjs

# --- the service ---
FROM python:3.11-slim-bookworm
# open3d's Python module links libusb, udev, EGL, GL and X11 (the run-time part of
# scripts/system-deps.sh; its firmware toolchain, PostgreSQL, Node and Chromium are not needed)
RUN apt-get update \
    && apt-get install -y --no-install-recommends libusb-1.0-0 libudev1 libegl1 libgl1 libx11-6 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
COPY backend backend
COPY calib_store calib_store
COPY hw hw
# the pinned set (constraints.txt, as `make setup`), without the dev extras
RUN pip install --no-cache-dir -c constraints.txt . && rm -rf build
COPY --from=frontend /src/frontend/dist /app/frontend/dist
# a non-root user, in dialout (the controller's /dev/ttyUSB*) and video (/dev/video*); /data is
# created here so a new named volume gets its owner
RUN useradd --system --create-home --uid 10001 --groups dialout,video vergecal \
    && mkdir /data && chown vergecal:vergecal /data
USER vergecal
ENV VERGECAL_DATA_DIR=/data \
    VERGECAL_FRONTEND_DIR=/app/frontend/dist \
    PYTHONUNBUFFERED=1
VOLUME /data
# 8000: the dashboard and API (VERGECAL_PORT); 8080: the 3D viewer (VERGECAL_VIEWER_PORT)
EXPOSE 8000 8080
# the health route needs no log-in and answers 200 while the service runs (missing hardware too)
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('VERGECAL_PORT', '8000') + '/api/health', timeout=4)"]
CMD ["vergecal", "serve", "--host", "0.0.0.0"]
