# Student workflow (GitHub Classroom): on every push, run the public cases of the course notebooks
# and write points and per-function results to the job summary. Hidden cases are graded later by
# the instructor. It installs the light kit: numpy, matplotlib, Jupyter's kernel, no Pinocchio.
#
# INSTRUCTOR: edit the one line marked below: where your course publishes the kit, as pip reads it
# (a package index name, a git URL or a wheel URL). Students never edit this file.
name: check
on: [push, workflow_dispatch]

env:
  KINEGRADE_PACKAGE: "kinegrade @ git+https://github.com/COURSE/kinegrade"  # <- INSTRUCTOR: edit this line

jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: install the light kit (what `kinegrade check` needs)
        run: python -m pip install --quiet "$KINEGRADE_PACKAGE"
      # exit 0 whatever the results (a push is never red for a failing case); add --strict to make
      # the job fail while a public case fails
      - name: public cases
        run: kinegrade check 01_rotations.ipynb 02_quaternions.ipynb 03_forward_kinematics.ipynb 04_character_animation.ipynb --summary "$GITHUB_STEP_SUMMARY"
