# Instructor workflow: grade a class in parallel shards, then merge them into one gradebook.
# Run it from the Actions tab ("Run workflow"); the submissions folder is in the repository (e.g.
# written by `kinegrade collect`), or fetched in the "submissions" step. Set the repository secret
# KINEGRADE_SECRET: hidden cases are seeded from it. More shards: lengthen the matrix list (at most 256
# jobs); the shard count and the merge follow it.
name: grade-class
on:
  workflow_dispatch:
    inputs:
      submissions:
        description: "folder of SUBMISSIONS/<student>/<notebook>.ipynb"
        required: true
        default: "examples/submissions"

jobs:
  grade:
    runs-on: ubuntu-latest
    strategy:
      fail-fast: false
      matrix:
        shard: [0, 1, 2, 3]
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: install bubblewrap and the kit
        run: |
          sudo apt-get update -qq && sudo apt-get install -y -qq bubblewrap
          # Ubuntu 23.10+ (ubuntu-24.04, ubuntu-latest): AppArmor blocks the user namespaces bubblewrap needs
          if [ -e /proc/sys/kernel/apparmor_restrict_unprivileged_userns ]; then
            sudo sysctl -w kernel.apparmor_restrict_unprivileged_userns=0
          fi
          make install
      - name: grade shard ${{ matrix.shard }} of ${{ strategy.job-total }}
        env:
          KINEGRADE_SECRET: ${{ secrets.KINEGRADE_SECRET }}
        run: .venv/bin/kinegrade grade "${{ inputs.submissions }}" --shard ${{ matrix.shard }}/${{ strategy.job-total }} --out grades-${{ matrix.shard }} --jobs 2 --sandbox bubblewrap
      - uses: actions/upload-artifact@v4
        with:
          name: grades-${{ matrix.shard }}
          path: grades-${{ matrix.shard }}

  merge:
    needs: grade
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - run: make install
      - uses: actions/download-artifact@v4
        with:
          pattern: grades-*
      - name: merge the shards
        run: .venv/bin/kinegrade merge grades-* --out grades
      - uses: actions/upload-artifact@v4
        with:
          name: grades
          path: grades
