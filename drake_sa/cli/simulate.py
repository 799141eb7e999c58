"""``drake-sa simulate``: one trial of a scenario, with its metrics, trace and recording."""

from __future__ import annotations

import argparse
import sys

from drake_sa.cli.outputs import (
    DURATION,
    SEED,
    SET_HELP,
    check_out_dir,
    default_out_dir,
    nonempty_path,
    setting,
)
from drake_sa.common.paths import DEFAULT_SCENARIO
from drake_sa.common.yaml_schema import Range
from drake_sa.errors import OptionError, ScenarioError
from drake_sa.sim.conditions import CONDITIONS, GAZE_CONDITIONS, USER_KINDS

#: --realtime: a target rate (or 0, as fast as possible). Below 0.1 a trial is a slide show (the
#: default 30 s one would take over 5 minutes; 1e-9 never ended); above 100, a typo.
REALTIME = Range(0.1, 100.0, "", "0.1 is ten times slower than real time")


def realtime_rate(text: str) -> float:
    """An argparse type for --realtime: 0 (as fast as possible) or a rate in REALTIME."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if value == 0:
        return 0.0
    problem = REALTIME.problem(value)
    if problem:
        raise argparse.ArgumentTypeError("must be 0 (as fast as possible) or "
                                         + problem.removeprefix("must be "))
    return value
#: A person at the Meshcat page, live: how long the trial waits for their first input before
#: its time limit starts counting anyway [s] (finding the page and the keys takes a while).
MESHCAT_INPUT_WAIT_S = 600.0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("simulate", help="run one trial and write its results",
                              description="Run one trial of a scenario and write metrics.json, "
                              "trace.csv and (with Meshcat) recording.html into the output folder.")
    p.add_argument("--scenario", type=nonempty_path, default=DEFAULT_SCENARIO,
                   help="scenario YAML file (default: %(default)s)")
    p.add_argument("--condition", choices=CONDITIONS, default="teleop",
                   help="who commands the arm (default: %(default)s)")
    p.add_argument("--seed", type=SEED, default=None, help="override the scenario's seed")
    p.add_argument("--user", choices=USER_KINDS, default=None,
                   help="override the scenario's user: a simulated one, or 'meshcat' to drive "
                   "the arm yourself from the Meshcat page (keyboard or gamepad; use "
                   "--realtime 1)")
    p.add_argument("--duration", type=DURATION, default=None,
                   help="override the scenario's time limit [s]")
    p.add_argument("--set", type=setting, action="append", default=[], metavar="KEY=VALUE",
                   dest="settings", help=SET_HELP)
    p.add_argument("--episode-out", type=nonempty_path, default=None, metavar="DIR",
                   help="with a gaze condition: also write the trial's gaze as an episode folder "
                   "(image px; one event, the goal at the end) for drake-sa replay")
    p.add_argument("--out", type=nonempty_path, default=None,
                   help="output folder (default: a new folder under runs/)")
    p.add_argument("--meshcat", action=argparse.BooleanOptionalAction, default=True,
                   help="serve the Meshcat view and save its recording (default: on)")
    p.add_argument("--realtime", type=realtime_rate, default=0.0, metavar="RATE",
                   help="target real-time rate in [0.1, 100], e.g. 1.0 to watch live (default: "
                   "0, as fast as possible)")
    p.add_argument("--wait-for-browser", action=argparse.BooleanOptionalAction, default=None,
                   help="start the trial only once a browser has the Meshcat page open "
                   "(default: on for a live run, --realtime > 0 or --user meshcat, from a "
                   "terminal)")
    p.add_argument("--serve", action=argparse.BooleanOptionalAction, default=None,
                   help="after the trial, keep the Meshcat page (with the trial's replay) up "
                   "until Ctrl-C (default: on when run from a terminal)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # Everything that can be checked without a trial is, before Drake is even imported.
    out = args.out or default_out_dir(args.condition)
    check_out_dir(out, "--out")
    if args.episode_out is not None:
        if args.condition not in GAZE_CONDITIONS:
            raise OptionError(f"--episode-out needs a gaze condition "
                              f"({', '.join(GAZE_CONDITIONS)}), not {args.condition}")
        check_out_dir(args.episode_out, "--episode-out")
    if args.wait_for_browser and not args.meshcat:
        raise OptionError("--wait-for-browser needs Meshcat (drop --no-meshcat)")
    from drake_sa.sim.scenario import load_scenario
    from drake_sa.sim.trial import run_trial, write_outputs

    # The flags that set scenario fields are checked as those fields, the error naming the flag.
    flags = (("seed", "--seed", args.seed), ("user.kind", "--user", args.user),
             ("duration", "--duration", args.duration))
    keys = [s.key for s in args.settings]
    if len(set(keys)) != len(keys):
        raise OptionError(f"--set: a key is set twice ({', '.join(keys)})")
    overrides = {s.key: (s.flag, s.value) for s in args.settings}
    for key, flag, value in flags:
        if value is not None:
            if key in overrides:
                raise OptionError(f"{overrides[key][0]}: {key} is set by {flag} too; give it once")
            overrides[key] = (flag, value)
    scenario = load_scenario(args.scenario, overrides)
    if scenario.user.kind == "meshcat" and not args.meshcat:
        where = "--user meshcat" if args.user else f"{args.scenario}: user.kind: meshcat"
        raise OptionError(f"{where} needs Meshcat (drop --no-meshcat)")
    meshcat, before_start = None, None
    interactive = sys.stdin.isatty() and sys.stdout.isatty()
    person = scenario.user.kind == "meshcat"
    live = args.realtime > 0 or person
    # A person gets time to find the keys: their clock starts at their first input. (Not when
    # the trial runs faster than real time, where nobody could react.)
    input_wait = MESHCAT_INPUT_WAIT_S if person and args.realtime > 0 else 0.0
    goal = None
    if person:
        from drake_sa.sim.diagram import user_goal_index

        goal = scenario.goals[user_goal_index(scenario)].object
        clock = ("starts at your first input" if input_wait
                 else "runs from the start (--realtime 0)")
        print(f"Your goal: the {goal} (ringed in yellow on the page). The trial's "
              f"{scenario.duration:g} s {clock}; Esc stops it.", flush=True)
    waited = {"browser": False}
    if args.meshcat:
        from drake_sa.viz.live_view import start_meshcat, wait_for_browser

        meshcat = start_meshcat(with_keys=person, goal=goal)
        wait = args.wait_for_browser if args.wait_for_browser is not None else (
            live and interactive)
        if wait:
            print(f"Meshcat: {meshcat.web_url()} — open it in a browser; the trial starts "
                  "when it connects (Ctrl-C quits)", flush=True)

            def before_start() -> None:
                wait_for_browser(meshcat)
                waited["browser"] = True
        else:
            print(f"Meshcat: {meshcat.web_url()} (open it in a browser)", flush=True)
    out.mkdir(parents=True, exist_ok=True)
    try:
        result = run_trial(scenario, args.condition, meshcat, args.realtime,
                           video_path=out / "gaze_heatmap.mp4", progress=True,
                           input_wait_s=input_wait, before_start=before_start)
    except ScenarioError as e:  # found while building: say which file it came from
        raise ScenarioError(f"{args.scenario}: {e}") from None
    except KeyboardInterrupt:
        if before_start is None or waited["browser"]:
            raise
        print("No browser connected; nothing was run.")
        return 130
    write_outputs(result, out, meshcat)
    if args.episode_out is not None:
        if result.episode is None:
            raise OptionError(f"--episode-out {args.episode_out}: the trial logged no gaze "
                              "samples to write")
        from drake_sa.trackers.episodes import write_episode
        write_episode(result.episode, args.episode_out)
        print(f"Gaze episode in {args.episode_out}/")
    m = result.metrics
    outcome = trial_outcome(m, scenario.duration)
    print(f"{m['condition']} (seed {m['seed']}): {outcome}; simulated {m['sim_time_s']:.2f} s "
          f"in {m['wall_time_s']:.2f} s of wall time "
          f"({m['sim_time_s'] / max(m['wall_time_s'], 1e-9):.2f}x real time)")
    print(f"Results in {out}/: " + ", ".join(sorted(p.name for p in out.iterdir())))
    if meshcat is not None and (args.serve if args.serve is not None else interactive):
        from drake_sa.viz.live_view import serve_until_interrupted

        print(f"Serving the trial's replay at {meshcat.web_url()} (the page's Animation "
              f"controls play it; also saved as {out / 'recording.html'}). Ctrl-C quits.",
              flush=True)
        serve_until_interrupted()
    return 0


def trial_outcome(metrics: dict, duration: float) -> str:
    """The final line's verdict: reached, stopped by the user (Esc), or out of time."""
    goal = metrics["goal"]
    if metrics["success"]:
        return f"reached the {goal} in {metrics['completion_time_s']:.2f} s"
    if metrics.get("stopped_by_user"):
        return (f"stopped_by_user: you stopped the trial (Esc) at {metrics['sim_time_s']:.2f} s, "
                f"before reaching the {goal}")
    return f"did not reach the {goal} within {duration:g} s"
