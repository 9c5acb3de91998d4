"""corpus room: dance corpora loaded and their captures solved to the livedance skeleton.

``load_corpus(root)`` reads the ChoreoNet corpus or a manifest-described one (the parsers and
types are in :mod:`livedance.data`); captures are solved by :mod:`livedance.corpus.solve` and
cached by :mod:`livedance.corpus.cache`.
"""

from livedance.corpus.loader import load_corpus

__all__ = ["load_corpus"]
