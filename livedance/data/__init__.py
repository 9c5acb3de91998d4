"""data room: the parsers and types of dance data (corpus structures, ChoreoNet's files,
manifests, C3D, beat files).

``load_performances(root)`` reads the ChoreoNet music side; whole corpora with their solved
captures are loaded by :func:`livedance.corpus.load_corpus`.
"""

from livedance.data.choreonet import load_performances
from livedance.data.corpus import Corpus, FigureSpan, FigureTake, Performance

__all__ = ["Corpus", "FigureSpan", "FigureTake", "Performance", "load_performances"]
