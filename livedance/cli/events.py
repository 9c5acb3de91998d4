"""``livedance events summary LOG``: what a run did, from its ``--events`` log."""

from __future__ import annotations

from livedance.cli import add_command


def register(sub):
    p = add_command(
        sub,
        "events",
        help="read an event log written with --events (livedance play / live)",
        example="livedance events summary show.jsonl",
        description=(
            "'summary' prints what a run did from its JSON-lines event log: the sections of "
            "music, the styles decided (and when, with what confidence), the beats (tempo, "
            "how evenly they reached the sinks), the figures and how long before their start "
            "each was decided, the frames dropped.  A log cut by a crash is read up to its "
            "last whole line."
        ),
    )
    p.add_argument("action", choices=["summary"], help="what to do with the log")
    p.add_argument("log", help="the event log (JSON lines)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from livedance.sinks.eventlog import summary_of

    print(summary_of(args.log))
    return 0
