"""``livedance capture``: multicamera colour-marker motion capture (thesis §3.1).

Sub-commands: ``track`` (videos + calibration + first-frame labels -> C3D/CSV and a
visibility/residual report), ``calibrate`` (checkerboard/ChArUco videos -> calibration YAML or
JSON) and ``review`` (tracking overlays as a video; correct a marker from a frame on).
"""

from __future__ import annotations

import sys
from contextlib import nullcontext
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from livedance.capture.calib import (
    UP_AXES,
    Board,
    calibrate_views,
    read_calibration,
    write_calibration,
)
from livedance.capture.io import (
    output_names,
    read_marker_map,
    summary_table,
    write_positions_csv,
    write_report_csv,
    write_take_c3d,
)
from livedance.capture.labels import (
    Labels,
    LabelSet,
    check_labels,
    click_labels,
    read_labels,
    write_labels,
)
from livedance.capture.markers import JOINT_SET
from livedance.capture.review import draw_view, review_frame
from livedance.capture.tracker import TRACKED, MarkerTracker
from livedance.capture.video import open_take, write_bgr_video
from livedance.cli import add_command
from livedance.cli.checks import check_distinct
from livedance.cli.common import output_path
from livedance.errors import LivedanceError, atomic_output


def register(sub):
    p = add_command(
        sub,
        "capture",
        example="livedance capture track cam0.mp4 cam1.mp4 cam2.mp4 cam3.mp4 --calib cams.yaml "
                "--labels first.json -o take.c3d",
        description=(
            "Multicamera colour-marker motion capture (thesis §3.1).  Sub-commands:\n"
            "  calibrate VIDEOS -o cams.yaml     cameras from checkerboard/ChArUco videos\n"
            "  track VIDEOS --calib --labels -o take.c3d   markers -> C3D or CSV + report\n"
            "  review VIDEOS --calib --labels -o review.mp4   overlays; --correct FRAME\n"
            "See docs/capture.md for setting up cameras, markers and lighting."
        ),
    )
    csub = p.add_subparsers(dest="capture_command", metavar="SUBCOMMAND")
    _register_track(csub)
    _register_calibrate(csub)
    _register_review(csub)
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])
    return p


def _tracking_arguments(p) -> None:
    p.add_argument("videos", nargs="+", help="one synchronised video per camera, in the "
                                             "calibration's camera order")
    p.add_argument("--calib", required=True, help="camera calibration (.yaml/.yml/.json)")
    p.add_argument("--labels", required=True,
                   help="labels JSON: each marker's pixel in the first frame of every view "
                        "(written by --label)")
    p.add_argument("--threshold", type=float, default=3.0,
                   help="Mahalanobis distance of a marker-coloured pixel (3)")
    p.add_argument("--min-pixels", type=int, default=4,
                   help="candidate pixels for a marker to be visible in a view (4)")
    p.add_argument("--marker-radius", type=float, default=20.0,
                   help="marker radius in mm (20): sizes the search windows")
    p.add_argument("--max-residual", type=float, default=3.0,
                   help="reprojection error (px) beyond which a view is an outlier (3)")
    p.add_argument("--max-gap", type=float, default=0.5,
                   help="longest gap (s) a marker is carried by the prediction (0.5)")
    p.add_argument("--accel", type=float, default=25.0,
                   help="Kalman process noise: white acceleration, m/s² (25)")
    p.add_argument("--segment-tol", type=float, default=1.0,
                   help="scale of the joint set's segment-length tolerances (1; 0 turns the "
                        "segment-length check off)")


def _register_track(csub):
    pt = add_command(
        csub, "track", help="track the markers of a take into C3D (or CSV) with a report",
        example="livedance capture track cam0.mp4 cam1.mp4 cam2.mp4 cam3.mp4 --calib cams.yaml "
                "--labels first.json -o take.c3d --markers map.json --review review.mp4",
        description=(
            "Track labelled colour markers through N synchronised videos (thesis §3.1): (Cr, Cb) "
            "Gaussians learnt at the labels, candidates in Kalman-placed search windows, "
            "multi-view triangulation with outlier views dropped, constant-velocity Kalman "
            "smoothing and prediction over short gaps.  Writes the markers as C3D (mm, Z up) or "
            "CSV (-o take.csv) and a per-marker, per-frame report TAKE.report.csv (state, "
            "views, reprojection residual)."),
    )
    _tracking_arguments(pt)
    pt.add_argument("-o", "--output", required=True, help="output take: .c3d or .csv")
    pt.add_argument("--csv", action="store_true",
                    help="also write the positions as TAKE.csv next to the .c3d")
    pt.add_argument("--markers", help="marker map JSON {label name: C3D name}")
    pt.add_argument("--review", help="also write the review video (.mp4) of every view")
    pt.add_argument("--label", action="store_true",
                    help="click the markers in a window first and save them to --labels")
    pt.add_argument("--names", help="--label: comma-separated marker names (default: the "
                                    "marker map's keys, else the 17-marker joint set)")
    pt.add_argument("--label-frame", type=int, default=0, help="--label: the frame to click (0)")
    pt.add_argument("--force", action="store_true", help="overwrite output files")
    pt.set_defaults(func=run_track)


def _register_calibrate(csub):
    pc = add_command(
        csub, "calibrate", help="calibrate the cameras from checkerboard or ChArUco videos",
        example="livedance capture calibrate cam0.mp4 cam1.mp4 cam2.mp4 cam3.mp4 --cols 9 "
                "--rows 6 --square 40 -o cams.yaml",
        description=(
            "Calibrate N synchronised cameras with OpenCV from videos of a board moved in front "
            "of them: intrinsics and distortion per camera from the frames where it sees the "
            "board, extrinsics from the board's pose at one frame that every camera sees (the "
            "world frame: origin at the board's first corner; lay the board on the floor there "
            "and keep --up -z).  Prints the reprojection errors."),
    )
    pc.add_argument("videos", nargs="+", help="one synchronised board video per camera")
    pc.add_argument("-o", "--output", required=True, help="output calibration (.yaml or .json)")
    pc.add_argument("--board", choices=["checkerboard", "charuco"], default="checkerboard")
    pc.add_argument("--cols", type=int, default=9,
                    help="checkerboard: inner corners across; ChArUco: squares across (9)")
    pc.add_argument("--rows", type=int, default=6,
                    help="checkerboard: inner corners down; ChArUco: squares down (6)")
    pc.add_argument("--square", type=float, default=25.0, help="square side in mm (25)")
    pc.add_argument("--marker", type=float, default=18.0, help="ChArUco marker side in mm (18)")
    pc.add_argument("--dict", default="DICT_4X4_50", help="ChArUco dictionary (DICT_4X4_50)")
    pc.add_argument("--every", type=int, default=5, help="look for the board every N frames (5)")
    pc.add_argument("--origin-frame", type=int,
                    help="frame whose board pose is the world (default: the first frame every "
                         "camera sees the board)")
    pc.add_argument("--up", default="-z", help="board axis pointing up at the origin frame: -z "
                                               "for a board lying face up on the floor")
    pc.add_argument("--names", help="comma-separated camera names (default cam0, cam1, ...)")
    pc.add_argument("--force", action="store_true", help="overwrite the output file")
    pc.set_defaults(func=run_calibrate)


def _register_review(csub):
    pr = add_command(
        csub, "review", help="write the tracking overlays as a video; correct a marker",
        example="livedance capture review cam0.mp4 cam1.mp4 cam2.mp4 --calib cams.yaml "
                "--labels first.json -o review.mp4 --correct 240 --labels-out fixed.json",
        description=(
            "Track the take and draw, like thesis Fig. 3.3, every marker's search window, its "
            "candidate pixels, its reprojected 3D position (green) and the prediction that "
            "placed the window (yellow) on each view, tiled into an MP4.  --correct FRAME "
            "stops there and opens a window to click the markers that went wrong (skip the "
            "others); the clicks are saved as a correction in --labels-out, which 'capture "
            "track' then applies from that frame on."),
    )
    _tracking_arguments(pr)
    pr.add_argument("-o", "--output", help="review video (.mp4)")
    pr.add_argument("--views", help="comma-separated view indices to draw (default all)")
    pr.add_argument("--correct", type=int, metavar="FRAME",
                    help="open the click window at FRAME to correct markers")
    pr.add_argument("--labels-out", help="--correct: where to write the corrected labels")
    pr.add_argument("--force", action="store_true", help="overwrite output files")
    pr.set_defaults(func=run_review)


# ---------------------------------------------------------------------------------------------


def _progress(total: int, desc: str):
    return tqdm(total=total or None, desc=desc, unit="frame", leave=False,
                disable=not sys.stderr.isatty())


def _open(args):
    """Calibration, checked videos and labels of a tracking command."""
    calib = read_calibration(args.calib)
    take = open_take(args.videos, calib)
    labels = None
    if not getattr(args, "label", False):
        labels = read_labels(args.labels)
        check_labels(labels, [m.size for m in take.metas], n_frames=take.n_frames)
    return calib, take, labels


def _check_tracking_options(args) -> None:
    """The tracker's options, checked before any file is read."""
    for name, v in (("--threshold", args.threshold), ("--marker-radius", args.marker_radius),
                    ("--max-residual", args.max_residual), ("--accel", args.accel)):
        if not v > 0:
            raise LivedanceError(f"{name} must be positive, got {v:g}")
    if args.min_pixels < 1 or args.max_gap < 0 or args.segment_tol < 0:
        raise LivedanceError("--min-pixels must be >= 1, --max-gap and --segment-tol >= 0")


def _inputs(args) -> list[tuple[str, str | None]]:
    """The input files of a tracking command, for :func:`check_distinct`."""
    ins = [("VIDEOS", v) for v in args.videos] + [("--calib", args.calib)]
    if not getattr(args, "label", False):
        ins.append(("--labels", args.labels))
    return ins + [("--markers", getattr(args, "markers", None))]


def _tracker(args, calib, labels, fps, keep_masks=False):
    return MarkerTracker(calib, labels, fps, threshold=args.threshold,
                         min_pixels=args.min_pixels, marker_radius=args.marker_radius / 1000.0,
                         max_residual_px=args.max_residual, max_gap=args.max_gap,
                         accel_std=args.accel,
                         segments=None if args.segment_tol > 0 else (),
                         segment_tol=args.segment_tol or 1.0, keep_masks=keep_masks)


def _frames_at(take, k: int):
    for i, imgs in enumerate(take.frames()):
        if i == k:
            return imgs
    raise LivedanceError(f"{take.paths[0]}: frame {k} is past the end of the take")


def _never_seen(res, where: str) -> None:
    never = [n for m, n in enumerate(res.names) if not np.any(res.state[:, m] == TRACKED)]
    if never:
        raise LivedanceError(f"{where}: marker(s) {', '.join(never)} never seen in two views "
                             f"(check their labels, colours and the calibration)")


def run_track(args) -> int:
    _check_tracking_options(args)
    out = output_path(args.output, args.force)
    if out.suffix.lower() not in (".c3d", ".csv"):
        raise LivedanceError(f"{out}: the take is written as .c3d or .csv")
    report = output_path(out.with_name(out.stem + ".report.csv"), args.force)
    csv_out = (output_path(out.with_suffix(".csv"), args.force)
               if args.csv and out.suffix.lower() == ".c3d" else None)
    review = output_path(args.review, args.force) if args.review else None
    if review is not None and review.suffix.lower() != ".mp4":
        raise LivedanceError(f"{review}: the review video is written as .mp4")
    check_distinct([("-o", out), ("the report", report), ("--csv", csv_out),
                    ("--review", review), ("--labels", args.labels if args.label else None)],
                   _inputs(args))
    mapping = read_marker_map(args.markers) if args.markers else None
    calib, take, labels = _open(args)
    if args.label:
        lab_path = output_path(args.labels, args.force)
        names = ([n.strip() for n in args.names.split(",") if n.strip()] if args.names
                 else list(mapping) if mapping else list(JOINT_SET))
        imgs = _frames_at(take, args.label_frame)
        s = click_labels(imgs, names, args.label_frame)
        labels = Labels(names, [s], lab_path, len(imgs))
        write_labels(lab_path, labels)
        print(f"{lab_path}: labels of {len(names)} markers in {len(imgs)} views")
        check_labels(labels, [m.size for m in take.metas], n_frames=take.n_frames)
    names_out = output_names(labels.names, mapping, args.markers or "")
    tracker = _tracker(args, calib, labels, take.fps, keep_masks=review is not None)
    bar = _progress(take.n_frames, "tracking")

    def frames():
        for imgs in take.frames():
            fr = tracker.process_online(imgs)
            bar.update(1)
            yield imgs, fr

    # the review video is renamed into place only with the take (a refused take leaves none)
    with atomic_output(review) if review is not None else nullcontext() as tmp:
        try:
            if review is not None:
                write_bgr_video(tmp, (review_frame(imgs, fr, calib, labels.names)
                                      for imgs, fr in frames()), fps=take.fps, force=True)
            else:
                for _ in frames():
                    pass
        finally:
            bar.close()
        res = tracker.finish()
        if res.n_frames == 0:
            raise LivedanceError(f"{take.paths[0]}: no frames decoded")
        _never_seen(res, str(labels.source or args.labels))
    if out.suffix.lower() == ".c3d":
        write_take_c3d(out, res, calib, names_out)
    else:
        write_positions_csv(out, res, names_out)
    if csv_out is not None:
        write_positions_csv(csv_out, res, names_out)
    write_report_csv(report, res, names_out)
    st = res.state
    print(summary_table(res, names_out))
    print(f"{out}: {len(names_out)} markers, {res.n_frames} frames at {res.fps:g} fps; "
          f"{100 * np.mean(st == 0):.1f} % of marker-frames tracked, "
          f"{100 * np.mean(st == 1):.1f} % predicted, {100 * np.mean(st == 2):.1f} % lost")
    print(f"{report}: per-frame visibility and residual report"
          + (f"; {csv_out}: positions" if csv_out else "")
          + (f"; {review}: review video" if review else ""))
    return 0


def run_review(args) -> int:
    _check_tracking_options(args)
    if args.output is None and args.correct is None:
        raise LivedanceError("give -o review.mp4 and/or --correct FRAME")
    out = output_path(args.output, args.force) if args.output else None
    if out is not None and out.suffix.lower() != ".mp4":
        raise LivedanceError(f"{out}: the review video is written as .mp4")
    fixed = None
    if args.correct is not None:
        if not args.labels_out:
            raise LivedanceError("--correct needs --labels-out (where the corrected labels go)")
        fixed = output_path(args.labels_out, args.force)
    check_distinct([("-o", out), ("--labels-out", fixed)], _inputs(args))
    calib, take, labels = _open(args)
    views = None
    if args.views:
        try:
            views = [int(v) for v in args.views.split(",")]
        except ValueError:
            raise LivedanceError(f"--views {args.views!r}: expected indices like 0,2") from None
        bad = [v for v in views if not 0 <= v < len(calib)]
        if bad:
            raise LivedanceError(f"--views: no view {bad[0]} (there are {len(calib)})")
    if args.correct is not None and take.n_frames and args.correct >= take.n_frames:
        raise LivedanceError(f"--correct {args.correct}: the take has {take.n_frames} frames")
    tracker = _tracker(args, calib, labels, take.fps, keep_masks=True)
    bar = _progress(take.n_frames, "reviewing")
    stop: dict = {}

    def frames():
        for imgs in take.frames():
            fr = tracker.process_online(imgs)
            bar.update(1)
            if args.correct is not None and fr.frame == args.correct:
                stop["imgs"], stop["fr"] = imgs, fr
                if out is not None:
                    yield review_frame(imgs, fr, calib, labels.names, views)
                return
            yield review_frame(imgs, fr, calib, labels.names, views)

    try:
        if out is not None:
            write_bgr_video(out, frames(), fps=take.fps, force=args.force)
        else:
            for _ in frames():
                pass
    finally:
        bar.close()
    if out is not None:
        print(f"{out}: review of {tracker.t} frames")
    if fixed is not None:
        if "fr" not in stop:
            raise LivedanceError(f"--correct {args.correct}: the take ended before that frame")
        imgs, fr = stop["imgs"], stop["fr"]
        drawn = [draw_view(im, fr, v, calib, labels.names, "click the markers to correct; "
                           "n to skip") for v, im in enumerate(imgs)]
        s = click_labels(imgs, labels.names, args.correct, overlays=drawn)
        keep = {n: a for n, a in s.pixels.items() if np.isfinite(a).all(axis=1).sum() >= 2}
        if not keep:
            print(f"{fixed}: nothing to correct (no marker clicked in two views)")
            return 0
        new = labels.with_correction(LabelSet(args.correct, keep))
        write_labels(fixed, new)
        print(f"{fixed}: correction of {', '.join(keep)} from frame {args.correct}")
    return 0


def run_calibrate(args) -> int:
    out = output_path(args.output, args.force)
    if out.suffix.lower() not in (".yaml", ".yml", ".json"):
        raise LivedanceError(f"{out}: calibration files are .yaml, .yml or .json")
    if args.up not in UP_AXES:
        raise LivedanceError(f"--up {args.up!r}: one of {', '.join(UP_AXES)}")
    if args.every < 1:
        raise LivedanceError("--every must be >= 1")
    check_distinct([("-o", out)], [("VIDEOS", v) for v in args.videos])
    board = Board(args.board, args.cols, args.rows, args.square / 1000.0, args.marker / 1000.0,
                  args.dict)
    take = open_take(args.videos)
    names = ([n.strip() for n in args.names.split(",")] if args.names
             else [f"cam{i}" for i in range(len(args.videos))])
    if len(names) != len(args.videos):
        raise LivedanceError(f"--names gives {len(names)} names for {len(args.videos)} videos")
    det: list[dict] = [{} for _ in args.videos]
    bar = _progress(take.n_frames, "finding the board")
    try:
        for k, imgs in enumerate(take.frames()):
            bar.update(1)
            if k % args.every and k != args.origin_frame:
                continue
            for v, img in enumerate(imgs):
                d = board.detect(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
                if d is not None:
                    det[v][k] = d
    finally:
        bar.close()
    calib, rep = calibrate_views(det, [m.size for m in take.metas], names, args.origin_frame,
                                 args.up, where=[str(p) for p in take.paths])
    write_calibration(out, calib)
    for line in rep.lines(names):
        print(line)
    print(f"{Path(out)}: {len(calib)} cameras, world = the board at frame {rep.origin_frame} "
          f"(up {args.up})")
    return 0
