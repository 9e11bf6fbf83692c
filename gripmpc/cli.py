"""gripmpc: human-like grip-force control for robot-to-human handovers.

Examples:
    gripmpc data info ../handovers_dataset/dataset_pairwise          # what a data set holds
    gripmpc data info recording.csv --json                           # the same, one JSON object
    gripmpc data synth out/synth --pairs 13 --per-set 10 --seed 0    # Handovers@RPL-layout synthetic data
    gripmpc data synth out/w --masses 0.8 1.0 1.2 1.4 1.6 1.8 2.0    # seven weight classes
    gripmpc train out/synth --out out/model                          # the paper's LSTM recipe
    gripmpc train out/w --recipe extended --masses 0.8 1.0 1.2 1.6 1.8 2.0 --out out/mw   # 1.4 kg held out
    gripmpc evaluate out/model out/synth --json out/eval.json        # the folder train --out wrote
    gripmpc evaluate out/mw out/w --masses 0.8 1.0 1.2 1.4 1.6 1.8 2.0    # per weight class
    gripmpc simulate --out out/sim --set "baton_mass: 1.8"            # a simulated robot-to-human handover
    gripmpc campaign robustness --runs 1000 --out out/robustness     # randomized handovers, 2 processes
    gripmpc campaign robustness --runs 1000 --out out/r --engine ray --address auto   # on a Ray cluster
    gripmpc benchmark population --runs 200 --out out/bench          # the five release policies, paired
    gripmpc simulate --as-hardware "udpm://239.255.76.67:7667?ttl=0"  # the simulated robot, over LCM
    gripmpc hardware --lcm "udpm://239.255.76.67:7667?ttl=0" --duration 4 --out out/hw   # the controller

Exit status: 0 on success, 1 when a run fails its own check (a handover that does not end in its scenario's
expected outcome), 2 on bad usage or input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def _int_list(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def _masses(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected masses in kg, e.g. 0.8 or 0.8,1.4, got {text!r}"
        ) from None


def _add_data_options(parser: argparse.ArgumentParser) -> None:
    """Options every command that reads a data set shares."""
    parser.add_argument(
        "data", type=Path, help="Handovers@RPL tree or zip, one handover folder, or a long-form CSV"
    )
    parser.add_argument(
        "--settings",
        type=_int_list,
        default=None,
        help="Handovers@RPL settings to read, e.g. 1,2 (default: 1, the 0.8 kg baton; 1,2 with --masses)",
    )
    parser.add_argument(
        "--masses",
        type=_masses,
        nargs="+",
        metavar="KG",
        help="weight classes to read [kg], e.g. --masses 0.8 1.0 1.4: the settings' batons of these masses "
        "and the MassX.Ykg folders of synthetic data (default: the settings only)",
    )
    parser.add_argument(
        "--mass-kg",
        type=float,
        default=0.0,
        help="object mass [kg] of handovers whose path names no setting or weight class (the real sample: "
        "0.8); needed by a model that reads the held mass",
    )
    parser.add_argument(
        "--directions",
        choices=["both", "forward", "reverse"],
        default="both",
        help="handovers (participant 1 gives), handovers_reverse (participant 2 gives), or both",
    )
    parser.add_argument(
        "--exclude",
        action="append",
        default=[],
        metavar="GLOB",
        help="skip folders or files whose path matches GLOB (repeatable)",
    )
    parser.add_argument("--strict", action="store_true", help="stop at the first unusable handover")


def _load(args: argparse.Namespace, data: Path | None = None):
    from gripmpc.data import load_handovers

    masses = [m for group in args.masses for m in group] if args.masses else None
    settings = args.settings if args.settings is not None else ([1, 2] if masses else [1])
    return load_handovers(
        args.data if data is None else data,
        settings=settings,
        masses=masses,
        directions=args.directions,
        exclude=args.exclude,
        strict=args.strict,
        unknown_mass_kg=args.mass_kg,
    )


def _usable_handovers(args: argparse.Namespace, data: Path | None = None) -> list:
    """The usable handovers of ``data`` (default ``args.data``); ValueError naming the path when none is."""
    data = args.data if data is None else data
    report = _load(args, data)
    if not report.handovers:
        reasons = ", ".join(f"{n} {reason}" for reason, n in report.skipped_reasons.items())
        hint = f"; {report.include_hint} reads the handovers left out" if report.include_hint else ""
        raise ValueError(
            f"{data}: no usable handover (skipped: {reasons or 'none'}){hint}; --strict shows the first"
        )
    return report.handovers


def _data_info(args: argparse.Namespace) -> int:
    report = _load(args)
    summary = report.summary()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(report.format_summary())
    return 0


def _data_synth(args: argparse.Namespace) -> int:
    from gripmpc.data import SynthConfig, write_synthetic

    masses = tuple(m for group in args.masses for m in group) if args.masses else ()
    config = SynthConfig(
        pairs=args.pairs, per_set=args.per_set, settings=tuple(args.settings), seed=args.seed, masses=masses
    )
    written = write_synthetic(args.out, config, zipped=args.zip, progress=not args.quiet)
    print(f"wrote {written} handovers under {args.out}")
    if masses:
        every = " ".join(f"{m:g}" for m in sorted(masses))
        print(f"read them all with: gripmpc data info {args.out} --masses {every}")
    elif len(config.settings) > 1:
        print(
            "gripmpc reads setting 1 by default; all of them: --settings "
            + ",".join(map(str, config.settings))
        )
    return 0


def _train(args: argparse.Namespace) -> int:
    from gripmpc.models import recipe, train

    overrides = {
        "batch_size": args.batch_size,
        "seed": args.seed,
        "hidden_size": args.hidden_size,
        "num_layers": args.num_layers,
        "threads": args.threads,
        "test_pairs": tuple(args.test_pairs) if args.test_pairs else None,
    }
    for name in ("epochs", "lr", "t_e_max_ms", "windows_per_handover"):
        if getattr(args, name) is not None:
            overrides[name] = getattr(args, name)
    config = recipe(args.recipe, **overrides)
    metrics = train(config, _usable_handovers(args), args.out, progress=not args.quiet)
    print(json.dumps(metrics, indent=2))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from gripmpc.models import evaluate, format_evaluation

    baselines = _usable_handovers(args, args.baselines_from) if args.baselines_from else None
    result = evaluate(
        args.model,
        _usable_handovers(args),
        test_pairs=args.test_pairs,
        seed=args.seed,
        baseline_handovers=baselines,
    )
    result["command"] = "gripmpc " + " ".join(_evaluate_argv(args))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    print(format_evaluation(result))
    print(f"reproduce: {result['command']}")
    return 0


def _fit_constant(args: argparse.Namespace) -> int:
    from gripmpc.models.constant import fit_constant_forecaster

    constant = fit_constant_forecaster(args.model, _usable_handovers(args), test_pairs=args.test_pairs)
    path = constant.save(args.out)
    print(f"constant-mean forecaster: {constant.horizon} samples, {constant.fitted_on}")
    print(f"wrote {path}")
    return 0


def _evaluate_argv(args: argparse.Namespace) -> list[str]:
    """The ``gripmpc evaluate`` arguments that give the same figures (no --json)."""
    argv = ["evaluate", str(args.model), str(args.data)]
    if args.settings is not None:
        argv += ["--settings", ",".join(map(str, args.settings))]
    if args.mass_kg:
        argv += ["--mass-kg", f"{args.mass_kg:g}"]
    if args.directions != "both":
        argv += ["--directions", args.directions]
    for pattern in args.exclude:
        argv += ["--exclude", pattern]
    if args.test_pairs:
        argv += ["--test-pairs", ",".join(map(str, args.test_pairs))]
    if args.baselines_from:
        argv += ["--baselines-from", str(args.baselines_from)]
    if args.seed:
        argv += ["--seed", str(args.seed)]
    if args.masses:  # last: it takes every value that follows
        argv += ["--masses", *(f"{m:g}" for group in args.masses for m in group)]
    return argv


def simulate_command(args: argparse.Namespace) -> int:
    """``gripmpc simulate`` and ``examples/handover_diagram.py``: load and check the scenario, run it, print
    the metrics and the files written; with ``--meshcat``, keep the live view up afterwards.

    Returns:
        0 if the run ended in the scenario's expected outcome (``transferred``; ``kept`` when the taker aborts
        and does not come back; or the scenario's ``expected_outcome``), else 1.

    Raises:
        ValueError: for a bad scenario file, ``--set`` item or viewer option (exit status 2).
    """
    if getattr(args, "as_hardware", None):
        return _simulate_as_hardware(args)
    from gripmpc.systems.run import run
    from gripmpc.systems.scenario import load_scenario, validate_scenario

    viewer_options = {
        "--linger": args.linger,
        "--meshcat-host": args.meshcat_host,
        "--meshcat-port": args.meshcat_port,
    }
    given = [name for name, value in viewer_options.items() if value is not None]
    if given and not args.meshcat:
        raise ValueError(f"{', '.join(given)}: only with --meshcat")
    scenario = load_scenario(args.scenario, overrides=args.set)
    validate_scenario(scenario)  # before anything is written or served
    live = None
    if args.meshcat:
        from gripmpc.systems.viewer import LOCAL_HOST, start_meshcat

        live = start_meshcat(args.meshcat_host or LOCAL_HOST, args.meshcat_port)
        print(f"Meshcat live view: {live.web_url()}", file=sys.stderr)
    metrics = run(scenario, args.out, meshcat=live, save_signals=args.save_signals)
    print(json.dumps({k: v for k, v in metrics.items() if k != "outputs"}, indent=2))
    for name, path in metrics["outputs"].items():
        print(f"wrote {name}: {path}")
    verdict = "as expected" if metrics["ok"] else f"expected {metrics['expected_outcome']}"
    print(f"outcome: {metrics['outcome']} ({verdict}): {metrics['reason']}", file=sys.stderr)
    if live is not None:
        from gripmpc.systems.viewer import linger

        until = "Ctrl-C" if args.linger is None else f"{args.linger:g} s"
        print(f"Meshcat replays the run at {live.web_url()} until {until}", file=sys.stderr, flush=True)
        linger(live, args.linger)
    return 0 if metrics["ok"] else 1


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a number of seconds >= 0, got {text!r}")
    return value


def add_simulate_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``gripmpc simulate`` and ``examples/handover_diagram.py``."""
    parser.add_argument(
        "--scenario", type=Path, help="HandoverScenario YAML file (default: built-in scenario)"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one scenario field, e.g. --set baton_mass=1.8 (repeatable)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out/handover"),
        help="output folder for metrics.json, handover.png, replay.html, scenario.yaml (and signals.npz); "
        "default: out/handover under the current directory, overwritten by the next run",
    )
    parser.add_argument(
        "--meshcat",
        action="store_true",
        help="also serve a live Meshcat view on localhost; after the run it replays the run until Ctrl-C "
        "(or --linger)",
    )
    parser.add_argument(
        "--meshcat-host",
        metavar="HOST",
        help="with --meshcat: the interface to listen on (default localhost, this machine alone; 0.0.0.0 = "
        "every interface, so other machines can watch)",
    )
    parser.add_argument(
        "--meshcat-port",
        type=int,
        metavar="PORT",
        help="with --meshcat: TCP port (default: first free from 7000)",
    )
    parser.add_argument(
        "--linger",
        type=_seconds,
        metavar="SECONDS",
        help="with --meshcat: keep the view up this long after the run, then exit (default: until Ctrl-C)",
    )
    parser.add_argument(
        "--save-signals",
        action="store_true",
        help="also write signals.npz: the run's raw signals (poses, contacts, forces, grips, wrench)",
    )


def _scenario_and_hardware(args: argparse.Namespace):
    """The scenario and the hardware config of ``simulate --as-hardware`` and ``hardware``: ``--set`` items
    named ``hardware.<field>`` go to the :class:`gripmpc.hardware.HardwareConfig`, the others to the
    scenario."""
    from gripmpc.hardware import load_hardware_config
    from gripmpc.systems.scenario import load_scenario

    mine = [item[len("hardware.") :] for item in args.set if item.startswith("hardware.")]
    rest = [item for item in args.set if not item.startswith("hardware.")]
    return load_scenario(args.scenario, overrides=rest), load_hardware_config(
        args.hardware_config, overrides=mine
    )


def _simulate_as_hardware(args: argparse.Namespace) -> int:
    """``gripmpc simulate --as-hardware URL``: the simulated robot over LCM, in real time; judged as a plain
    simulation (metrics.json with its outcome). Exit 0 if the outcome is the scenario's expected one."""
    import dataclasses as dc

    from pydrake.lcm import DrakeLcm

    from gripmpc.hardware import StandIn
    from gripmpc.hardware.loop import run_standin

    scenario, config = _scenario_and_hardware(args)
    config = dc.replace(config, lcm_url=args.as_hardware)
    lcm = DrakeLcm(config.lcm_url)
    standin = StandIn(scenario, config, lcm)
    print(
        f"stand-in: waiting for the first command on {config.command_channel} ({config.lcm_url})",
        file=sys.stderr,
    )
    run_standin(standin, lcm)
    metrics = standin.write(args.out)
    print(json.dumps({k: v for k, v in metrics.items() if k != "outputs"}, indent=2))
    for name, path in metrics["outputs"].items():
        print(f"wrote {name}: {path}")
    verdict = "as expected" if metrics["ok"] else f"expected {metrics['expected_outcome']}"
    print(f"outcome: {metrics['outcome']} ({verdict}): {metrics['reason']}", file=sys.stderr)
    return 0 if metrics["ok"] else 1


def _hardware(args: argparse.Namespace) -> int:
    """``gripmpc hardware``: the controller over LCM in real time, or ``--replay`` of a recorded run.

    Returns:
        0 on a clean stop (Ctrl-C, SIGTERM or ``--duration``); 1 if the run ends faulted (stale wrench or a
        controller fault) or a replay differs.
    """
    import dataclasses as dc
    import signal

    import numpy as np

    from gripmpc.hardware.config import dump_hardware_config

    if args.replay is not None:
        return _hardware_replay(args)
    scenario, config = _scenario_and_hardware(args)
    if args.lcm:
        config = dc.replace(config, lcm_url=args.lcm)
    from pydrake.lcm import DrakeLcm

    from gripmpc.hardware import ControllerStation
    from gripmpc.hardware.loop import run_controller
    from gripmpc.systems.scenario import dump_scenario

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    written = {
        "scenario": str(dump_scenario(scenario, out / "scenario.yaml")),
        "hardware": str(dump_hardware_config(config, out / "hardware.yaml")),
    }
    lcm = DrakeLcm(config.lcm_url)
    station = ControllerStation(scenario, config, lcm, log_path=out / "controller.lcmlog")
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))  # a clean stop, as Ctrl-C
    print(f"controller: {config.lcm_url}, commands on {config.command_channel}", file=sys.stderr)
    run_controller(
        station,
        lcm,
        duration=args.duration,
        should_stop=lambda: bool(stop),
        status_stream=None if args.quiet else sys.stderr,
    )
    np.savez_compressed(out / "signals.npz", **station.signals())
    written["signals"] = str(out / "signals.npz")
    written["log"] = str(out / "controller.lcmlog")
    written["metrics"] = str(out / "metrics.json")
    metrics = {**station.metrics(), "outputs": written}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    print(json.dumps({k: v for k, v in metrics.items() if k != "outputs"}, indent=2))
    for name, path in written.items():
        print(f"wrote {name}: {path}")
    print(f"controller: stopped after {metrics['duration_s']:.2f} s, gripper left holding", file=sys.stderr)
    return 1 if metrics["faulted"] else 0


def _hardware_replay(args: argparse.Namespace) -> int:
    """``gripmpc hardware --replay DIR``: DIR's controller.lcmlog through a fresh controller with DIR's
    scenario.yaml and hardware.yaml; exit 0 if every command is reproduced exactly."""
    from gripmpc.hardware import load_hardware_config, replay_log
    from gripmpc.systems.scenario import load_scenario

    run_dir = args.replay
    scenario = load_scenario(run_dir / "scenario.yaml")
    config = load_hardware_config(run_dir / "hardware.yaml")
    result = replay_log(run_dir / "controller.lcmlog", scenario, config)
    print(json.dumps(result, indent=2))
    return 0 if result["identical"] == result["ticks"] else 1


def _add_hardware_options(parser: argparse.ArgumentParser) -> None:
    """``--hardware-config``, shared by ``hardware`` and ``simulate --as-hardware``."""
    parser.add_argument(
        "--hardware-config",
        type=Path,
        help="HardwareConfig YAML (channels, watchdog, WSG mapping); --set hardware.<field>=... on top",
    )


def _campaign(args: argparse.Namespace) -> int:
    from gripmpc.campaigns.engine import run_campaign
    from gripmpc.campaigns.report import write_report
    from gripmpc.campaigns.spec import load_spec

    spec = load_spec(args.spec, seed=args.seed)
    campaign = run_campaign(
        spec,
        args.runs,
        args.out,
        workers=args.workers,
        engine=args.engine,
        address=args.address,
        resume=args.resume,
        progress=not args.quiet,
    )
    written = write_report(spec, campaign, args.out)
    summary = json.loads(written["summary"].read_text())
    print(json.dumps(summary, indent=2))
    print(f"wrote runs: {args.out / 'runs.jsonl'}")
    for name, path in written.items():
        print(f"wrote {name}: {path}")
    return 0


def _benchmark(args: argparse.Namespace) -> int:
    from gripmpc.campaigns.benchmark import format_benchmark, run_benchmark
    from gripmpc.campaigns.spec import load_spec

    spec = load_spec(args.spec, seed=args.seed)
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    result = run_benchmark(
        spec,
        policies,
        args.runs,
        args.out,
        workers=args.workers,
        engine=args.engine,
        address=args.address,
        resume=args.resume,
        default_policy=args.default_policy,
        progress=not args.quiet,
    )
    print(format_benchmark(result))
    for name in ("benchmark.json", "benchmark.md", "benchmark.png"):
        print(f"wrote {name}: {args.out / name}")
    return 0


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def _add_campaign_options(parser: argparse.ArgumentParser) -> None:
    """Options ``gripmpc campaign`` and ``gripmpc benchmark`` share."""
    parser.add_argument(
        "spec", type=Path, help="campaign spec YAML, or a shipped spec's name (robustness, population)"
    )
    parser.add_argument("--runs", type=_positive_int, required=True, help="number of runs (per policy)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--workers",
        type=_positive_int,
        default=2,
        help="processes, or CPUs of a local Ray instance (default 2)",
    )
    parser.add_argument(
        "--engine", choices=["local", "ray"], default="local", help="process pool (default) or Ray"
    )
    parser.add_argument(
        "--address", help="with --engine ray: a running Ray cluster (e.g. auto, ray://host:10001)"
    )
    parser.add_argument("--resume", action="store_true", help="keep the runs already in --out, run the rest")
    parser.add_argument("--seed", type=int, help="campaign seed (default: the spec's)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gripmpc", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True)

    data = commands.add_parser("data", help="inspect or generate handover data")
    data_actions = data.add_subparsers(dest="action", required=True)
    info = data_actions.add_parser("info", help="summarise a data set: pairs, handovers, skipped, rate")
    _add_data_options(info)
    info.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    info.set_defaults(run=_data_info)

    synth = data_actions.add_parser("synth", help="write a synthetic data set in the Handovers@RPL layout")
    synth.add_argument("out", type=Path, help="output folder (gets dataset_pairwise/...)")
    synth.add_argument("--pairs", type=int, default=13, help="participant pairs (default 13)")
    synth.add_argument("--per-set", type=int, default=10, help="handovers per set and direction (default 10)")
    synth.add_argument(
        "--settings", type=_int_list, default=[1, 2], help="settings to generate (default 1,2)"
    )
    synth.add_argument(
        "--masses",
        type=_masses,
        nargs="+",
        metavar="KG",
        help="weight classes [kg] in place of --settings, e.g. --masses 0.8 1.0 1.2 1.4 1.6 1.8 2.0 (0.8 and "
        "1.8 are written as settings 1 and 2, the others as MassX.Ykg folders)",
    )
    synth.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    synth.add_argument("--zip", action="store_true", help="write zips, as the published data set does")
    synth.add_argument("--quiet", action="store_true", help="no progress bar")
    synth.set_defaults(run=_data_synth)

    train = commands.add_parser("train", help="train the LSTM grip-force forecaster (the paper's recipe)")
    _add_data_options(train)
    train.add_argument("--out", type=Path, required=True, help="output folder for checkpoint, metrics, plots")
    train.add_argument(
        "--test-pairs", type=_int_list, help="held-out pairs (default: the two highest-numbered)"
    )
    train.add_argument(
        "--recipe",
        choices=["paper", "extended"],
        default="paper",
        help="paper (default): windows end 250-0 ms before the grip crossing; extended: they also end during "
        "the transfer (up to +300 ms) and the model reads the held mass (train across weight classes)",
    )
    train.add_argument(
        "--t-e-max-ms",
        type=float,
        help="latest window end t_e [ms] relative to the grip crossing (default: the recipe's, 0 or 300)",
    )
    train.add_argument(
        "--windows-per-handover",
        type=int,
        help="fresh windows per handover and epoch (default: the recipe's)",
    )
    train.add_argument("--epochs", type=int, help="epochs (default: the recipe's, 100 or 40)")
    train.add_argument("--batch-size", type=int, default=30, help="batch size (default 30)")
    train.add_argument("--lr", type=float, help="Adam learning rate (default: the recipe's, 5e-4 or 2e-3)")
    train.add_argument("--hidden-size", type=int, default=40, help="LSTM hidden units (default 40)")
    train.add_argument("--num-layers", type=int, default=2, help="LSTM layers (default 2)")
    train.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    train.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.set_defaults(run=_train)

    evaluate = commands.add_parser(
        "evaluate", help="compare the LSTM with the loadshare and constant baselines"
    )
    evaluate.add_argument(
        "model", type=Path, help="forecaster checkpoint (.pt), or the folder gripmpc train --out wrote"
    )
    _add_data_options(evaluate)
    evaluate.add_argument("--test-pairs", type=_int_list, help="held-out pairs (default: the checkpoint's)")
    evaluate.add_argument(
        "--baselines-from",
        type=Path,
        metavar="TRAIN_DATA",
        help="fit the baselines on this data set (all of it, read with the same options) instead of the "
        "other pairs of DATA: for a test recording that holds nothing else, e.g. the real sample",
    )
    evaluate.add_argument(
        "--seed", type=int, default=0, help="seed of the fixed evaluation windows (default 0)"
    )
    evaluate.add_argument("--json", type=Path, metavar="OUT", help="also write the results as JSON to OUT")
    evaluate.set_defaults(run=_evaluate)

    fit_constant = commands.add_parser(
        "fit-constant",
        help="fit the constant-mean forecaster of a trained model's data (release_policy constant_forecast)",
        description="Fit the mean training grip trajectory (the constant baseline) on the training pairs of "
        "DATA, cut into MODEL's windows, and write it as a forecaster file (.npz) the constant_forecast "
        "release policy runs in place of the trained model. Read DATA with the options MODEL was trained "
        "with (--masses).",
    )
    fit_constant.add_argument(
        "model", type=Path, help="forecaster checkpoint (.pt), or the folder gripmpc train --out wrote"
    )
    _add_data_options(fit_constant)
    fit_constant.add_argument(
        "--test-pairs", type=_int_list, help="held-out pairs (default: the checkpoint's)"
    )
    fit_constant.add_argument("--out", type=Path, required=True, help="the .npz file to write")
    fit_constant.set_defaults(run=_fit_constant)

    simulate = commands.add_parser(
        "simulate",
        help="simulate a robot-to-human handover in Drake",
        description="Simulate one robot-to-human handover in Drake and judge it from the plant's truth. "
        "Writes metrics.json, handover.png, replay.html and scenario.yaml (with --save-signals also "
        "signals.npz) into --out, by default out/handover under the current directory.",
    )
    add_simulate_options(simulate)
    simulate.add_argument(
        "--as-hardware",
        metavar="URL",
        help="be the robot for `gripmpc hardware`: speak its LCM messages at URL in real time (the clock "
        "starts with the first command)",
    )
    _add_hardware_options(simulate)
    simulate.set_defaults(run=simulate_command)

    hardware = commands.add_parser(
        "hardware", help="run the grip controller on a robot over LCM (WSG 50 and F/T messages), in real time"
    )
    hardware.add_argument("--lcm", metavar="URL", help="LCM URL (default: the hardware config's lcm_url)")
    hardware.add_argument("--duration", type=float, help="stop after this many seconds (default: Ctrl-C)")
    hardware.add_argument("--out", type=Path, default=Path("out/hardware"), help="output folder")
    hardware.add_argument("--scenario", type=Path, help="scenario YAML with the controller's settings")
    hardware.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field, or hardware.<field> of the hardware config (repeatable)",
    )
    _add_hardware_options(hardware)
    hardware.add_argument(
        "--replay",
        type=Path,
        metavar="DIR",
        help="replay DIR/controller.lcmlog through a fresh controller and check its commands (offline)",
    )
    hardware.add_argument("--quiet", action="store_true", help="no status line")
    hardware.set_defaults(run=_hardware)

    campaign = commands.add_parser(
        "campaign", help="many randomized handovers of one spec: runs.jsonl, summary.json, report.html"
    )
    _add_campaign_options(campaign)
    campaign.set_defaults(run=_campaign)

    benchmark = commands.add_parser(
        "benchmark", help="release policies on the same sampled population: benchmark.json/.md/.png"
    )
    _add_campaign_options(benchmark)
    benchmark.add_argument(
        "--policies",
        default="lstm,threshold,loadshare,ramp,hold",
        help="comma-separated release policies (default: all five)",
    )
    benchmark.add_argument(
        "--default-policy", default="lstm", help="the policy the others are paired against (default lstm)"
    )
    benchmark.set_defaults(run=_benchmark)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except ValueError as e:  # our errors already say where and what
        print(f"gripmpc: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (`gripmpc data info ... | head`): not an error
        sys.stdout = None
        return 0
    except OSError as e:  # an output path that cannot be written (a file where a folder must go, no access)
        print(f"gripmpc: error: {e}", file=sys.stderr)
        return 2
