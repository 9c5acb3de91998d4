"""Outputs of the dance: the mannequin renderer and window (:mod:`livedance.sinks.render`),
MP4 export with the song (:mod:`livedance.sinks.video`), a synthetic test dancer for both
(:mod:`livedance.sinks.testfigure`), and the streaming sinks fed one :class:`~.base.Frame` at a
time by :class:`~.player.Player` — OSC (:mod:`.osc`), the VMC protocol (:mod:`.vmc`), a
streaming BVH recorder (:mod:`.bvhstream`) and the window (:mod:`.window`); see docs/sinks.md.
Modules import their GL/video/audio libraries lazily."""
