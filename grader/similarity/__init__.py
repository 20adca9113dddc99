"""``kinegrade similarity``: pairs of students whose code of one graded function is alike beyond chance.

``fingerprints`` normalises a function's code and fingerprints it, ``compare`` finds the pairs (and the
matches with public solutions), ``report`` writes similarity.csv and similarity.html; ``settings`` holds
the options. Only the command line imports this package.
"""
