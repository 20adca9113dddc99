# Student workflow (GitHub Classroom): on every push, run the public cases of the course notebooks
# and write points and per-function results to the job summary. Hidden cases are graded later by
# the instructor. KINEGRADE_PACKAGE is where the course publishes the kit (set by the instructor).
name: check
on: [push, workflow_dispatch]

env:
  KINEGRADE_PACKAGE: "kinegrade @ git+https://github.com/COURSE/kinegrade"

jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: install the grader
        run: |
          sudo apt-get update -qq && sudo apt-get install -y -qq bubblewrap
          python -m pip install --quiet "$KINEGRADE_PACKAGE"
      - name: public cases
        run: kinegrade check 01_rotations.ipynb 02_quaternions.ipynb 03_forward_kinematics.ipynb --summary "$GITHUB_STEP_SUMMARY"
