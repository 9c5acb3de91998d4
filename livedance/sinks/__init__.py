"""Outputs of the dance: the mannequin renderer and window (:mod:`livedance.sinks.avatar`),
MP4 export with the song (:mod:`livedance.sinks.video`), and a synthetic test dancer for both
(:mod:`livedance.sinks.testfigure`).  Modules import their GL/video libraries lazily."""
