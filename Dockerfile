# vergecal service image (Debian, Python 3.11); see docker-compose.yml.
FROM python:3.11-slim-bookworm
RUN apt-get update && apt-get install -y --no-install-recommends libusb-1.0-0 libgomp1 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md ./
COPY backend backend
COPY calib_store calib_store
COPY hw hw
RUN pip install --no-cache-dir .
ENV VERGECAL_DATA_DIR=/data
EXPOSE 8000 8080
CMD ["vergecal", "serve", "--host", "0.0.0.0", "--port", "8000"]
