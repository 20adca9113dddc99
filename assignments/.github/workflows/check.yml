# Student workflow (GitHub Classroom), written by `kinegrade release`: on every push, run the public cases
# of the course notebooks and write points and per-function results to the job summary. Hidden cases are
# graded later by the instructor. It installs the checker (numpy, matplotlib, Jupyter's kernel, no
# Pinocchio) from the wheel in this repository's kit/. Students never edit this file.
name: check
on: [push, workflow_dispatch]

env:
  KINEGRADE_PACKAGE: "./kit/kinegrade-0.2.0-py3-none-any.whl"

jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: install the checker (what `kinegrade check` needs)
        run: python -m pip install --quiet "$KINEGRADE_PACKAGE"
      # exit 0 whatever the results (a push is never red for a failing case); add --strict to make
      # the job fail while a public case fails
      - name: public cases
        run: kinegrade check 01_rotations.ipynb 02_quaternions.ipynb 03_forward_kinematics.ipynb 04_character_animation.ipynb 05_inverse_kinematics.ipynb --summary "$GITHUB_STEP_SUMMARY"
