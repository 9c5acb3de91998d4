"""The live room: the streaming engine, split into its parts (``docs/live.md``).

:class:`~livedance.live.engine.LiveEngine` orchestrates, block by block:

* :class:`~livedance.live.sections.LevelGate` — the stream cut into sections of music;
* :class:`livedance.audio.beats.OnlineBeatTracker` — beats, bar lines, tempo and meter, kept in
  a :class:`~livedance.live.beatlog.BeatLog`;
* the online :class:`livedance.audio.features.CSCC` / ``MFCC`` —
  :class:`~livedance.live.measure.CausalStandardiser` (the measure features) and
  :class:`~livedance.live.style_watch.StyleWatch` (the style windows and votes);
* :class:`~livedance.live.dances.Dances` — each dance's figures decided a few beats before they
  start (:class:`livedance.learn.online.OnlineChoreographer`), their motion made on the beat
  grid (:class:`livedance.motion.stream.MotionStream`), in a worker thread;
* :class:`~livedance.live.clock.DanceClock` — each output frame's beat position;
* :class:`~livedance.live.pose.PoseBlender` and :class:`livedance.motion.stream.FootPlanter` —
  the pose shown, on the floor;

and builds :class:`livedance.frames.Frame` s, which :class:`~livedance.live.source.EngineSource`
hands to :class:`livedance.sinks.player.Player` and the sinks.
"""
