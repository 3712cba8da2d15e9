# comet-hil service image: Python 3.11, Mesa (llvmpipe through EGL) for headless rendering,
# the package installed with the same command the README tests: pip install -e ".[service,ray]".
# Docker cannot run on the development machine of this project: this file is kept minimal and
# consistent with the tested install commands, but is not built in CI here.
FROM python:3.11-slim-bookworm

RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libegl1 libgl1 libgles2 libegl-mesa0 libgl1-mesa-dri libglx-mesa0 \
 && rm -rf /var/lib/apt/lists/*

ENV LIBGL_ALWAYS_SOFTWARE=1 \
    PYTHONUNBUFFERED=1 \
    COMET_HIL_DATA_DIR=/data/runs \
    COMET_HIL_CAMPAIGNS_DIR=/app/campaigns

WORKDIR /app
COPY pyproject.toml README.md ./
COPY harness ./harness
COPY gnc ./gnc
COPY renderer ./renderer
COPY dpu_interfaces ./dpu_interfaces
COPY campaigns ./campaigns
RUN pip install --no-cache-dir -e ".[service,ray]"

VOLUME /data
EXPOSE 8000
# COMET_HIL_API_TOKEN and COMET_HIL_DATABASE_URL come from the environment (see compose.yaml).
CMD ["comet-hil", "serve", "--host", "0.0.0.0", "--port", "8000"]
