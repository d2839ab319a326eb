"""`formation simulate`: plant and controllers in one process, no MAVLink.

Runs the mission once per requested controller with the in-process kernel (autopilot.inprocess),
turns each run into ``VehicleTrace`` objects, prints the Table-4-style report and writes
metrics.json and the plots.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeRemainingColumn

from autopilot.control import loop as C
from autopilot.control.registry import controller_names, get_controller
from autopilot.inprocess import COMPILING_MESSAGE, SimResult, needs_compile, simulate
from sitl import kernel as K

from .campaign.overrides import load_mission_with
from .errors import UserError
from .metrics import VehicleTrace
from .mission import Mission
from .output_dir import run_dir
from .report import print_report
from .run_report import run_metrics, write_run


def traces_from_result(result: SimResult) -> list[VehicleTrace]:
    log = result.log
    traces = []
    for i, name in enumerate(result.names):
        lg = log[:, i]
        extra = {
            "roll_cmd": lg[:, K.L_SP + C.SP_ROLL], "pitch_cmd": lg[:, K.L_SP + C.SP_PITCH],
            "thrust_cmd": lg[:, K.L_SP + C.SP_THRUST],
        }
        if result.kinds[i] == "quad":
            extra["disturbance"] = lg[:, K.L_DIST:K.L_DIST + 2]
            if result.estimated:  # what the loops saw, and its sigma (autopilot.metrics.estimate_metrics)
                extra["est_pos"] = lg[:, K.L_EST_POS:K.L_EST_POS + 3]
                extra["est_sigma"] = lg[:, K.L_EST_SIGMA:K.L_EST_SIGMA + 3]
            if get_controller(result.controller).has_estimate:
                extra["d_hat"] = lg[:, K.L_D_HAT:K.L_D_HAT + 2]
                extra["compensation"] = lg[:, K.L_D_HAT:K.L_D_HAT + 2] + lg[:, K.L_ST_V:K.L_ST_V + 2]
        traces.append(VehicleTrace(
            name=name, kind=result.kinds[i], t=result.t, pos=lg[:, K.L_POS:K.L_POS + 3],
            ref_pos=lg[:, K.L_REF_POS:K.L_REF_POS + 3], yaw=lg[:, K.L_EUL + 2],
            thrust_variation_n=float(result.command_variation[i, C.MET_THRUST_TV]),
            tilt_variation_rad=float(result.command_variation[i, C.MET_TILT_TV]),
            follows=result.followed[i], offset_m=result.offsets[i], extra=extra,
        ))
    return traces


def _progress_callback(progress: Progress, task: TaskID) -> Callable[[float], None]:
    return lambda t: progress.update(task, completed=t, t=t)


SimulationOutput = tuple[dict[str, dict], dict[str, list[VehicleTrace]], dict[str, SimResult]]


def run_simulation(mission: Mission, controllers: list[str], *, gains: str | None, rate_hz: float | None,
                   delay_ms: float, seed: int | None, console: Console, compensate_delay: bool = False,
                   show_progress: bool = True) -> SimulationOutput:
    results, runs, raw = {}, {}, {}
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[t]:.1f} s"),
                  TimeRemainingColumn(), console=console, disable=not show_progress, transient=True) as progress:
        for c in controllers:
            task = progress.add_task(f"simulate {c}", total=mission.duration_s, t=0.0)
            res = simulate(mission, controller=c, gains=gains, rate_hz=rate_hz, delay_ms=delay_ms, seed=seed,
                           predict_horizon_s=delay_ms / 1000.0 if compensate_delay else 0.0,
                           progress=_progress_callback(progress, task))
            traces = traces_from_result(res)
            results[c] = run_metrics(mission, traces, mission.duration_s)
            results[c]["realtime_factor"] = res.realtime_factor
            results[c]["rate_hz"] = res.rate_hz
            runs[c], raw[c] = traces, res
    return results, runs, raw


def is_disturbed(mission: Mission) -> bool:
    """Whether the mission applies a disturbance within its duration (else: no "after onset" figures)."""
    d = mission.disturbance
    return (d.paper or d.gust is not None) and d.onset_s < mission.duration_s


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", help="mission file (TOML)")
    p.add_argument("--controller", choices=[*controller_names(), "all"], help="default: the mission's")
    p.add_argument("--gains", choices=["paper", "tuned"], help="gain set (default: the mission's)")
    p.add_argument("--rate", type=float, metavar="HZ",
                   help="companion loop rate, 1..1000 Hz (default: the mission's [controller] rate_hz, else 1000)")
    p.add_argument("--delay-ms", type=float, default=0.0, metavar="MS", help="link delay of state and setpoints")
    p.add_argument("--compensate-delay", action="store_true",
                   help="predict each measured state forward over the delay (as `fly` does)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: a new out/<mission>-<UTC time>/, out/latest points at it)")
    p.add_argument("--seed", type=int, help="random seed (default: the mission's)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="set a mission key (repeatable), e.g. plant.a_scale=2.0 or vehicles.f1.start_ned_m=[1,2,-3]")


def run(args: argparse.Namespace) -> int:
    console = Console()
    mission = load_mission_with(args.mission, args.set)
    if args.rate is not None and not 1.0 <= args.rate <= 1000.0:
        raise UserError(f"--rate: expected a rate in 1..1000 Hz, got {args.rate:g}")
    if not 0.0 <= args.delay_ms <= 1000.0:
        raise UserError(f"--delay-ms: expected 0..1000 ms, got {args.delay_ms:g}")
    all_controllers = args.controller == "all"
    controllers = list(controller_names()) if all_controllers else [mission.resolve_controller(args.controller)]
    rate = mission.resolve_rate_hz("simulate", args.rate)
    gains = mission.resolve_gains("simulate", args.gains)
    for c in controllers if args.compensate_delay else ():
        if refused := get_controller(c).delay_compensation_refused(mission.gain_set(gains)):
            raise UserError(f"--compensate-delay: {refused}")
    if needs_compile():
        console.print(COMPILING_MESSAGE)
    results, runs, raw = run_simulation(mission, controllers, gains=gains, rate_hz=rate, delay_ms=args.delay_ms,
                                        seed=args.seed, console=console, show_progress=console.is_terminal,
                                        compensate_delay=args.compensate_delay)
    first = raw[controllers[0]]
    console.print(f"{mission.name}: {', '.join(controllers)}, gain set {gains!r}, "
                  f"loop rate {first.rate_hz:g} Hz, link delay {args.delay_ms:g} ms"
                  + (" (compensated)" if args.compensate_delay else ""))
    print_report(console, mission.name, results, mission.report.at_s, disturbed=is_disturbed(mission))
    for c, res in raw.items():
        console.print(f"{c}: {res.t[-1]:.0f} s simulated in {res.wall_time_s:.2f} s "
                      f"({res.realtime_factor:.0f}x real time), gain set {res.gains!r}, loop rate {res.rate_hz:g} Hz, "
                      f"delay {res.delay_ms:g} ms")
    extra = {"mode": "simulate", "gains": gains, "rate_hz": raw[controllers[0]].rate_hz, "delay_ms": args.delay_ms,
             "delay_compensation": args.compensate_delay}
    out = run_dir(mission.name, args.out)
    write_run(console, out, mission, runs, results, extra, plots=not args.no_plots)
    console.print(f"wrote {out / 'metrics.json'}")
    return 0
