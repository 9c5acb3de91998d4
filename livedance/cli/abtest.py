"""``livedance abtest make|serve|report``: the thesis' subjective A/B test (§6.4.2)."""

from __future__ import annotations

from livedance.cli import add_command


def register(sub):
    p = add_command(
        sub,
        "abtest",
        help="subjective A/B test of choreographies in a browser (thesis §6.4.2, Table 6.4)",
        example="livedance abtest make ../shared/data/choreonet --out kit && "
                "livedance abtest serve kit && livedance abtest report kit --plots plots",
        description=(
            "make: render ~15-s segments on bar lines for every condition of an A/B table "
            "(default: thesis Table 6.3 — original, best, likely, exchangeable, only "
            "transition) with a blind manifest; serve: run the test as a web page (consent, "
            "pairs side by side, -2..+2 scale, resumable, answers fsync'd to JSONL); report: "
            "Table 6.4's mean preferences with bootstrap CIs, sign tests and consistency."),
    )
    ss = p.add_subparsers(dest="abtest_command", metavar="STEP")
    ss.required = True

    m = add_command(ss, "make", help="render the clips and the blind manifest of a test",
                    example="livedance abtest make ../shared/data/choreonet --out kit "
                            "--pairs table.toml --seconds 15 --seed 1")
    m.add_argument("inputs", nargs="+", metavar="CORPUS_OR_SONGS",
                   help="a corpus folder (ChoreoNet or manifest) or song files")
    m.add_argument("--out", required=True, help="kit folder to create")
    m.add_argument("--pairs", help="table of conditions and A/B cells (TOML; default: thesis "
                                   "Table 6.3, 35 segments; without 'original' for songs)")
    m.add_argument("--seconds", type=float, default=15.0, help="segment length (s; 15)")
    m.add_argument("--seed", type=int, default=0, help="random seed of the layout (0)")
    m.add_argument("--size", default="640x360", help="clip size WxH (640x360)")
    m.add_argument("--fps", type=float, default=30.0, help="clip frame rate (30)")
    m.add_argument("--style", help="style code for songs (C, R, T), or only that style's "
                                   "corpus pieces")
    m.add_argument("--pieces", help="only these corpus pieces, e.g. C-2,R-3")
    m.add_argument("--jobs", type=int, help="worker processes (default: all cores)")
    m.add_argument("--title", default="", help="title shown to participants")
    m.add_argument("--force", action="store_true", help="replace an existing kit")
    m.set_defaults(func=run_make)

    s = add_command(ss, "serve", help="run the test as a web page",
                    example="livedance abtest serve kit --port 8080")
    s.add_argument("kit", help="kit folder made by 'abtest make'")
    s.add_argument("--port", type=int, default=8080, help="port (8080)")
    s.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (127.0.0.1; 0.0.0.0 for the whole network)")
    s.set_defaults(func=run_serve)

    r = add_command(ss, "report", help="Table 6.4 from the answers",
                    example="livedance abtest report kit --json report.json --plots plots")
    r.add_argument("kit", help="kit folder with answers.jsonl")
    r.add_argument("--json", dest="json_out", help="also write the report as JSON")
    r.add_argument("--plots", help="folder for matrix.png")
    r.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples (2000)")
    r.add_argument("--seed", type=int, default=0, help="bootstrap seed (0)")
    r.add_argument("--force", action="store_true", help="overwrite the JSON and PNG")
    r.set_defaults(func=run_report)
    return p


def run_make(args) -> int:
    from livedance.abtest.conditions import load_table
    from livedance.abtest.make import make_kit
    from livedance.cli.render import parse_size
    from livedance.errors import LivedanceError

    if args.jobs is not None and args.jobs < 1:
        raise LivedanceError("--jobs must be >= 1")
    table = load_table(args.pairs) if args.pairs else None
    res = make_kit(args.inputs, args.out, table, seconds=args.seconds, seed=args.seed,
                   size=parse_size(args.size), fps=args.fps, style=args.style, jobs=args.jobs,
                   force=args.force, title=args.title,
                   pieces=[x.strip() for x in args.pieces.split(",") if x.strip()]
                   if args.pieces else None)
    t = res["timing"]
    print(f"{res['out']}: {res['segments']} segments from {res['songs']} songs, "
          f"{res['clips']} clips, {res['trials']} trials; {t['total_s']:.0f} s with "
          f"{res['jobs']} jobs (analysis {t['analyse_s']:.0f} s, choreography "
          f"{t['choreograph_s']:.0f} s, rendering {t['render_s']:.0f} s)")
    for sid, why in res["skipped"].items():
        print(f"  skipped piece {sid}: {why}")
    return 0


def run_serve(args) -> int:
    from livedance.abtest.server import make_server
    from livedance.errors import LivedanceError

    if not 0 <= args.port <= 65535:
        raise LivedanceError(f"--port {args.port}: must be 0..65535")
    srv = make_server(args.kit, args.host, args.port)
    host, port = srv.server_address[:2]
    st = srv.study
    print(f"{args.kit}: {len(st.trials)} pairs, {len(st.participants)} participants so far; "
          f"serving http://{host}:{port}/ (Ctrl-C to stop)", flush=True)
    try:
        srv.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        srv.server_close()
    print(f"stopped; answers in {st.path}")
    return 0


def run_report(args) -> int:
    import json

    from livedance.abtest.report import analyse, format_report, plot_matrix
    from livedance.cli.common import output_path, plots_dir
    from livedance.errors import LivedanceError, atomic_write_bytes, check_readable_dir

    check_readable_dir(args.kit)
    if args.bootstrap < 100:
        raise LivedanceError("--bootstrap must be >= 100")
    js = output_path(args.json_out, args.force) if args.json_out else None
    d = plots_dir(args.plots)
    png = output_path(d / "matrix.png", args.force) if d else None
    rep = analyse(args.kit, args.bootstrap, args.seed)
    print(format_report(rep))
    if js:
        atomic_write_bytes(js, (json.dumps(rep, indent=1) + "\n").encode())
        print(f"{js}: report")
    if png:
        if not rep["answers"]:
            print(f"{png}: not written (no answers yet)")
        else:
            plot_matrix(rep, png)
            print(f"{png}: matrix")
    return 0
