# SSMA on Debian bookworm: the same set-up script as a developer machine runs.
#   docker build -f docker/Dockerfile -t ssma .
#   docker run --rm ssma make test
#   docker run --rm -v "$PWD/results:/ssma/results" ssma make scenario
FROM debian:bookworm
ENV DEBIAN_FRONTEND=noninteractive LANG=C.UTF-8
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates make sudo \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /ssma
# Package lists first, so the apt and pip layers are cached across source changes.
COPY scripts/apt-packages.txt scripts/setup.sh scripts/
COPY requirements.txt constraints.txt ./
RUN apt-get update && apt-get install -y --no-install-recommends \
      $(grep -v '^\s*#' scripts/apt-packages.txt | sed '/^\s*$/d') \
    && rm -rf /var/lib/apt/lists/*
COPY . .
RUN scripts/setup.sh
CMD ["make", "test"]
