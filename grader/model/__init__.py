"""The grader's value types, below every stage: what the stages hand each other.

Cases (``cases``), the values a harness brings back (``values``), a case's verdict (``verdicts``), results
from one case up to one student (``results``) and a notebook's status (``status``). Nothing here imports
the rest of the grader: the engine, the judge, the course and the reports all read and make these.
"""
