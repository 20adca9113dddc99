# The image the Kubernetes Indexed Job runs: the kit in /kit with its venv on PATH, and bubblewrap.
# Build from the kit's checkout: docker build -f examples/cluster/Dockerfile -t REGISTRY/kinegrade .
FROM python:3.11-slim-bookworm
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends bubblewrap make \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /kit
COPY . .
RUN make install
ENV PATH=/kit/.venv/bin:$PATH
