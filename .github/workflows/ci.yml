# The kit's own CI: `.ci/run`, as root, on every push and pull request. `.ci/run` installs bubblewrap,
# Chromium, slurm-wlm and munge, starts a one-node SLURM cluster and runs `make lint` and `make test`
# with the sandbox, browser, SLURM and cgroup tests required, not skipped. This file adds nothing to
# it (tests/test_workflows.py keeps it so), so that CI and `sudo .ci/run` on a machine are one thing.
name: ci
on:
  push:
  pull_request:
  workflow_dispatch:

jobs:
  test:
    runs-on: ubuntu-24.04
    timeout-minutes: 90
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: allow the user namespaces bubblewrap needs
        run: |
          # Ubuntu 23.10+ (ubuntu-24.04, ubuntu-latest): AppArmor blocks the user namespaces bubblewrap needs
          if [ -e /proc/sys/kernel/apparmor_restrict_unprivileged_userns ]; then
            sudo sysctl -w kernel.apparmor_restrict_unprivileged_userns=0
          fi
      - name: .ci/run (as root, with this job's Python)
        run: sudo env "PATH=$PATH" .ci/run
