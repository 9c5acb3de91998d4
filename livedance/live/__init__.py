"""The live room: the streaming engine and its clock (not built yet).

What it will connect, all of which already streams block by block:

* a source — :class:`livedance.audio.live.LiveInput` (PortAudio) or
  :class:`livedance.audio.live.ReplayAsLive` (a file played as if live);
* :class:`livedance.audio.beats.OnlineBeatTracker` — beats, bar lines, tempo, meter and the
  predicted next beat/downbeat after every block;
* :class:`livedance.audio.features.CSCC` / ``MFCC`` online forms — the measure features for H^m
  and the style classifier;
* the choreography decoded measure by measure with bounded lookahead (the lattice of
  :mod:`livedance.learn.decode` restricted to the bars known so far);
* :class:`livedance.motion.synthesize.MotionGenerator` — today it solves a whole choreography
  jointly; its streaming form solves MLPG over the current figure plus one figure of lookahead
  on the predicted beat grid and emits frames at the output clock;
* sinks — :class:`livedance.sinks.avatar.AvatarWindow`, and OSC/VMC senders (to be written).
"""
