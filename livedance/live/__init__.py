"""The live room: the streaming engine and its clock (``docs/live.md``).

:class:`~livedance.live.engine.LiveEngine` connects, block by block:

* a source — :class:`livedance.audio.live.LiveInput` (PortAudio) or
  :class:`livedance.audio.live.ReplayAsLive` (a file played as if live);
* :class:`livedance.audio.beats.OnlineBeatTracker` — beats, bar lines, tempo and meter;
* the online :class:`livedance.audio.features.CSCC` / ``MFCC`` — the measure features (pooled,
  standardised causally) and the style classifier's window;
* :class:`livedance.learn.online.OnlineChoreographer` — each figure decided a few beats before
  it starts, on a window of the beat/bar lattice;
* :class:`livedance.motion.stream.MotionStream` and ``FootPlanter`` — the figure's motion on
  the beat grid, read on the dance clock, feet planted causally;

and :class:`~livedance.live.source.EngineSource` hands its frames to the
:class:`livedance.sinks.player.Player` and the sinks (OSC, VMC, BVH, window).
"""
