# vergecal service image (Debian 12, Python 3.11); see docker-compose.yml.
FROM python:3.11-slim-bookworm
# open3d links libusb, EGL, GL and X11 (the same list as scripts/system-deps.sh)
RUN apt-get update && apt-get install -y --no-install-recommends \
        libusb-1.0-0 libegl1 libgl1 libx11-6 libgomp1 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
COPY backend backend
COPY calib_store calib_store
COPY hw hw
COPY frontend frontend
RUN pip install --no-cache-dir -c constraints.txt .
ENV VERGECAL_DATA_DIR=/data \
    VERGECAL_FRONTEND_DIR=/app/frontend
EXPOSE 8000
CMD ["vergecal", "serve", "--host", "0.0.0.0", "--port", "8000"]
