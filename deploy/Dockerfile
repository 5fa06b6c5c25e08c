# One image for every anicov role: the entrypoint is the `anicov` console script and
# the role is its subcommand (router, world, tracker, agent, run, report, ...).
#
# The project and all its dependencies are installed from wheels built on the host into
# the build context (deploy/docker/wheelhouse/), so `docker build` needs no network. Build
# with the script, which fills the wheelhouse first:
#
#   deploy/docker/build-image.sh                            # base built from Debian packages
#   deploy/docker/build-image.sh --base python:3.11-slim    # with a registry
#
# or by hand, into empty directories (Python 3.11 on the host; see deploy/docker/README.md):
#
#   python3.11 -m pip wheel . -w deploy/docker/wheelhouse/deps
#   mkdir -p deploy/docker/wheelhouse/project
#   mv deploy/docker/wheelhouse/deps/anicov-*.whl deploy/docker/wheelhouse/project/
#   docker build -f deploy/Dockerfile -t anicov .
#
# BASE must provide Python 3.11 (the wheels' ABI) with the venv module, and useradd:
# an official python:3.11-slim image, or anicov-base:bookworm from build-base.sh.
# Nothing here depends on how the base was made.

ARG BASE=python:3.11-slim

# Stage "deps": the virtual environment with every dependency, and nothing of anicov, so
# that editing the project leaves this stage (and the runtime layer copied from it)
# cached. pip and setuptools are taken out again: the runtime needs neither.
FROM ${BASE} AS deps
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1
RUN python3 -m venv /opt/anicov
COPY deploy/docker/wheelhouse/deps/ /wheels/deps/
# deps/ holds exactly one resolved set (build-image.sh sees to it). numpy's and scipy's
# own test suites (~60 MB) are never run in a deployment image.
RUN /opt/anicov/bin/pip install --no-index --no-deps /wheels/deps/*.whl \
 && find /opt/anicov/lib/python3*/site-packages/numpy /opt/anicov/lib/python3*/site-packages/scipy \
        -type d -name tests -prune -exec rm -rf {} + \
 && /opt/anicov/bin/pip uninstall -q -y setuptools pip

# Stage "project": anicov alone, installed under a prefix of its own (/opt/project, with
# scripts pointing at /opt/anicov/bin/python), then checked merged into the venv exactly
# as the runtime stage will merge it. pip comes back from the interpreter's bundled
# ensurepip wheel: no network.
FROM deps AS project
RUN /opt/anicov/bin/python -m ensurepip >/dev/null
COPY deploy/docker/wheelhouse/project/ /wheels/project/
RUN /opt/anicov/bin/python -m pip install -q --no-index --no-deps --no-warn-script-location \
        --prefix /opt/project /wheels/project/anicov-*.whl \
 && cp -a /opt/project/. /opt/anicov/ \
 && /opt/anicov/bin/python -m pip check \
 && /opt/anicov/bin/anicov --help >/dev/null

FROM ${BASE}
LABEL org.opencontainers.image.title="anicov" \
      org.opencontainers.image.description="Distributed anisotropic coverage control over Eclipse Zenoh: one image, every role a subcommand" \
      org.opencontainers.image.licenses="Apache-2.0"
ENV PATH=/opt/anicov/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MPLBACKEND=Agg \
    LANG=C.UTF-8
COPY --from=deps /opt/anicov /opt/anicov
# A fixed, unprivileged uid/gid (10001), so volume ownership is predictable. /results is
# where runs write (MCAP, report): created here, owned by that user, so a named volume
# mounted on it starts out writable (Docker copies the ownership into a new volume).
RUN useradd --uid 10001 --user-group --create-home --home-dir /home/anicov \
        --shell /usr/sbin/nologin anicov \
 && mkdir -p /results \
 && chown anicov:anicov /results
USER anicov
WORKDIR /results
# matplotlib's font cache, built once here instead of in every container's first report.
RUN python -c "import matplotlib.font_manager"
# Last, and small: the project itself (root-owned, read-only for the user).
COPY --from=project /opt/project/ /opt/anicov/
# No init process inside: run with `docker run --init` / compose `init: true` (Docker's
# own tini), which forwards SIGTERM/SIGINT and reaps orphans; this works with any BASE.
ENTRYPOINT ["anicov"]
CMD ["--help"]
