"""Code that runs in the student's kernel: real modules, linted and typed, shipped into the kernel as source text.

``codec`` (a case's arguments in, a returned value out, as JSON data) and ``harness_cell`` (call one graded
function on its cases and publish what came back) are pasted, in that order, into the body of the
token-named harness function that ``engine/harness.py`` defines in a run's first harness cell (the later ones
only call it); the grader's own process imports
``codec`` for trusted code (``call_in_process``). Neither imports the grader, nor the other: they import the
standard library, numpy and IPython only, have no ``from __future__`` line (it cannot stand inside a
function), and every name they bind becomes a local of the harness function, out of the student's reach.
``engine/kernel_boot.py`` is the kernel's other code: a script started before ipykernel.
"""
