"""data room: corpus structures and readers.

``load_corpus(root)`` reads the ChoreoNet corpus or a manifest-described one (see
:mod:`livedance.data.manifest`); ``load_performances(root)`` only the ChoreoNet music side.
"""

from livedance.data.choreonet import load_performances
from livedance.data.corpus import Corpus, FigureSpan, FigureTake, Performance
from livedance.data.loader import load_corpus

__all__ = ["Corpus", "FigureSpan", "FigureTake", "Performance", "load_corpus",
           "load_performances"]
