"""Command line: ``cosim run | validate | check | bench | sweep | report | pack | diagnose``.

User mistakes (bad scenario fields, missing files, a directory that is not a run) print
one line ``error: <field>: <problem>`` and exit with code 2, without a traceback.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shlex
import sys
from importlib import resources
from pathlib import Path

from cosim.configload import ConfigError
from cosim.evaluation import BASELINE_EPISODES

EXIT_USER_ERROR = 2
EXIT_DIVERGED = 3
"""A learning run stopped on a non-finite number; its finished epochs were written."""
EXIT_NO_SPACE = 4
"""The disk (or quota) filled up while writing; no run was left looking complete."""
EXIT_BROKEN_PIPE = 141
"""Standard output was closed early (``cosim validate x.yaml | head``): 128 + SIGPIPE,
what a shell reports for a Unix tool stopped the same way."""


def default_scenario_path() -> Path:
    return Path(str(resources.files("cosim") / "scenarios" / "default.yaml"))


def _scenario(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from cosim.scenario import load_scenario

    path = Path(args.file) if args.file else default_scenario_path()
    return load_scenario(path, args.set or [])


def _limits(args: argparse.Namespace, out: Path) -> tuple[int, int]:
    """``--max-memory`` / ``--max-disk`` in bytes (defaults: 80 % of RAM, 90 % of free disk)."""
    from cosim import resources

    mem = getattr(args, "max_memory", None)
    disk = getattr(args, "max_disk", None)
    return (
        resources.default_max_memory()
        if mem is None
        else resources.parse_size(mem, "--max-memory"),
        resources.default_max_disk(out)
        if disk is None
        else resources.parse_size(disk, "--max-disk"),
    )


def cmd_validate(args: argparse.Namespace) -> int:
    from cosim import resources
    from cosim.scenario import dump_scenario

    sc = _scenario(args)
    sys.stdout.write(dump_scenario(sc))
    limits = _limits(args, Path(args.out) if args.out else Path("runs") / sc.name)
    sys.stdout.write("\n".join(resources.summary_lines(sc, *limits)) + "\n")
    resources.check_limits(sc, *limits)
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    """Import plugin modules and run the conformance check of every kind they add."""
    import learners
    from channels.config import ChannelConfig
    from channels.conformance import check_channel
    from cosim.scenario import import_plugins
    from cosim.tasks import TaskConfig
    from cosim.tasks.conformance import check_task
    from learners.conformance import check_learners

    registries = {
        "task": (TaskConfig.registry, check_task),
        "learner": (learners.LearnerConfig.registry, check_learners),
        "channel": (ChannelConfig.registry, check_channel),
    }
    before = {what: set(reg) for what, (reg, _) in registries.items()}
    import_plugins(list(args.modules), "modules")
    failed, found = 0, 0
    for what, (reg, check) in registries.items():
        for kind in sorted(set(reg) - before[what]):
            found += 1
            try:
                check(reg[kind]())  # type: ignore[operator]
            except Exception as exc:
                failed += 1
                print(f"FAIL {what} {kind}: {type(exc).__name__}: {exc}")
            else:
                print(f"ok   {what} {kind}")
    if not found:
        raise ConfigError("modules", "they register no task, learner or channel kind")
    return 1 if failed else 0


def _shell_line(head: list[str], sets: list[str] | None, tail: list[str]) -> str:
    """A command line to paste into a shell: each ``--set`` value quoted as one word
    (``learner.actor={kind: entity, ...}`` holds spaces and braces)."""
    words = [*head, *itertools.chain.from_iterable(("--set", s) for s in sets or [])]
    return shlex.join([*words, *tail])


def cmd_run(args: argparse.Namespace) -> int:
    from cosim import stopping
    from cosim.outputs import check_writable
    from cosim.resources import check_limits
    from cosim.runner import run_to_dir

    sc = _scenario(args)
    out = Path(args.out) if args.out else Path("runs") / sc.name
    check_writable(out)
    check_limits(sc, *_limits(args, out))
    try:
        with stopping.handling():
            summary = run_to_dir(
                sc, out, resume=args.resume, progress=None if not args.quiet else False
            )
    except stopping.Stopped as exc:
        again = _shell_line(
            ["cosim", "run", *([args.file] if args.file else [])],
            args.set,
            ["--out", str(out), "--resume"],
        )
        how = f"; resume with: {again}" if exc.checkpointed else ""
        print(f"{exc}{how}", file=sys.stderr)
        return exc.exit_code
    brief = {k: summary[k] for k in ("name", "steps", "wall_s") if k in summary}
    for key in ("final_eval_reward", "steps_per_s", "agent_slots_per_s"):
        if summary.get(key) is not None:
            brief[key] = summary[key]
    print(json.dumps(brief))
    print(f"results in {out}/", file=sys.stderr)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "memory":
        from cosim.bench import bench_memory

        for line in bench_memory(quick=args.quick):
            print(json.dumps(line), flush=True)
        return 0
    if args.what == "network":
        from cosim.bench import bench_network

        for line in bench_network(quick=args.quick):
            print(json.dumps(line), flush=True)
        return 0
    agents = _counts(args.agents, "--agents")
    threads = _counts(args.threads, "--threads") if args.threads else [None]
    if args.what != "step" and args.slots_per_step != "1":
        raise ConfigError("--slots-per-step", f"is for `bench step`, not `bench {args.what}`")
    if args.what == "heap":
        from learners.bench import heap_bench

        if min(agents) < 2:
            raise ConfigError("--agents", f"the heap bench needs >= 2 agents, got {min(agents)}")
        if args.threads:
            raise ConfigError("--threads", "the heap bench runs one torch thread")
        for n in agents:
            print(json.dumps(heap_bench(n, steps=args.steps)), flush=True)
        return 0
    if args.what == "actor":
        from learners.bench import actor_bench

        if min(agents) < 2:
            raise ConfigError("--agents", f"the actor bench needs >= 2 agents, got {min(agents)}")
        for n, t in itertools.product(agents, threads):
            print(json.dumps(actor_bench(n, steps=args.steps, threads=t)), flush=True)
        return 0
    if args.what == "step":
        from cosim.bench import bench_step

        slots = _counts(args.slots_per_step, "--slots-per-step")
        for n, t, k in itertools.product(agents, threads, slots):
            line = bench_step(
                n, steps=args.steps, threads=t or 1, activation=args.activation, slots_per_step=k
            )
            print(json.dumps(line), flush=True)
        return 0
    from cosim.bench import bench_train

    for n in agents:
        for t in threads:
            line = bench_train(steps=args.steps, agents=n, threads=t, activation=args.activation)
            print(json.dumps(line), flush=True)
    return 0


def _evaluation_args(sp: argparse.ArgumentParser, what: str) -> None:
    """``--eval-episodes`` and ``--workers`` of the commands that evaluate final learners."""
    sp.add_argument("--eval-episodes", type=int, default=0, help=f"{what} (0: off)")
    sp.add_argument("--workers", type=int, default=1, help="processes for the evaluations")


def _check_evaluation_args(args: argparse.Namespace) -> None:
    if args.eval_episodes < 0:
        raise ConfigError("--eval-episodes", "must be >= 0")
    if args.workers < 1:
        raise ConfigError("--workers", "must be >= 1")


def _counts(text: str, flag: str) -> list[int]:
    """``"2"`` or ``"2,8"``: positive integers (one benchmark line each)."""
    try:
        values = [int(v) for v in str(text).split(",")]
    except ValueError:
        raise ConfigError(flag, f"must be positive integers like 2 or 2,8, got {text!r}") from None
    bad = [v for v in values if v < 1]
    if bad:
        raise ConfigError(flag, f"must be >= 1, got {bad[0]}")
    return values


def cmd_sweep(args: argparse.Namespace) -> int:
    from cosim import stopping
    from cosim.outputs import check_writable
    from cosim.sweep import run_sweep

    check_writable(Path(args.out))
    with stopping.handling():
        result = run_sweep(
            Path(args.file),
            Path(args.out),
            overrides=args.set or [],
            workers=args.workers,
            backend=args.backend,
            scheduler=args.scheduler,
            progress=None if not args.quiet else False,
            limits=_limits(args, Path(args.out)),
        )
    for run_id, message, _user in result.failed:
        print(f"error: run {run_id}: {message}", file=sys.stderr)
    print(result.line(), file=sys.stderr)
    if result.stopped is not None:
        again = _shell_line(["cosim", "sweep", args.file], args.set, ["--out", args.out])
        print(f"stopped; resume with: {again}", file=sys.stderr)
        return 128 + result.stopped
    return result.exit_code


def cmd_report(args: argparse.Namespace) -> int:
    from cosim.report import write_report

    if args.baseline_episodes < 0:
        raise ConfigError("--baseline-episodes", "must be >= 0")
    _check_evaluation_args(args)
    out = write_report(
        [Path(d) for d in args.dir],
        Path(args.out) if args.out else None,
        baseline_episodes=args.baseline_episodes,
        eval_episodes=args.eval_episodes,
        workers=args.workers,
    )
    print(f"report in {out}/", file=sys.stderr)
    return 0


def cmd_pack(args: argparse.Namespace) -> int:
    from cosim.pack import pack_sweep

    _check_evaluation_args(args)
    say = None if args.quiet else (lambda line: print(line, file=sys.stderr))
    n = pack_sweep(
        Path(args.dir),
        Path(args.dest),
        eval_episodes=args.eval_episodes,
        workers=args.workers,
        progress=say,
    )
    print(f"packed {n} runs into {args.dest}/", file=sys.stderr)
    return 0


def cmd_diagnose(args: argparse.Namespace) -> int:
    from cosim.diagnose import diagnose_sweep

    if args.episodes < 1:
        raise ConfigError("--episodes", "must be >= 1")
    by_step = Path(args.by_step) if args.by_step else None
    if by_step is not None and by_step.suffix != ".csv":
        raise ConfigError("--by-step", "must name a .csv file (its figure goes beside it, .png)")
    from cosim.outputs import write_text

    if by_step is not None:  # any learner: written even where the table below has no row
        from cosim.diagnose import plot_rewards_by_step, rewards_by_step

        steps = rewards_by_step(Path(args.dir), args.episodes)
        write_text(by_step, steps.to_csv(index=False))
        plot_rewards_by_step(steps, by_step.with_suffix(".png"))
    try:
        table = diagnose_sweep(Path(args.dir), args.episodes)
    except ConfigError:
        if by_step is None:
            raise
        print(f"wrote {by_step}; no run of an actor-critic learner to diagnose", file=sys.stderr)
        return 0
    if args.csv:
        write_text(Path(args.csv), table.to_csv(index=False))
    shown = table.drop(columns=["run"]).set_index(["label", "seed"])
    sys.stdout.write(shown.to_string(float_format=lambda v: f"{v:.3f}") + "\n")
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    def scenario_args(sp: argparse.ArgumentParser) -> None:
        sp.add_argument(
            "file", nargs="?", help="scenario YAML (default: the built-in default scenario)"
        )
        sp.add_argument(
            "--set",
            action="append",
            metavar="KEY=VALUE",
            help="override a dotted key, e.g. network.channel.p=0.0183",
        )

    def limit_args(sp: argparse.ArgumentParser) -> None:
        sp.add_argument(
            "--max-memory",
            metavar="SIZE",
            help="refuse runs estimated to need more memory, e.g. 8G (default: 80%% of RAM)",
        )
        sp.add_argument(
            "--max-disk",
            metavar="SIZE",
            help="refuse runs whose outputs would take more, e.g. 50G "
            "(default: 90%% of the free space)",
        )

    sp = sub.add_parser("run", help="run a scenario and write its results")
    scenario_args(sp)
    limit_args(sp)
    sp.add_argument("--out", help="result directory (default: runs/<name>)")
    sp.add_argument(
        "--resume", action="store_true", help="continue from the last checkpoint in --out"
    )
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=cmd_run)

    sp = sub.add_parser(
        "validate", help="check a scenario; print the resolved config and its estimated needs"
    )
    scenario_args(sp)
    limit_args(sp)
    sp.add_argument("--out", help="where the run would write (for the disk limit)")
    sp.set_defaults(func=cmd_validate)

    sp = sub.add_parser(
        "check", help="run the conformance checks of the kinds that plugin modules add"
    )
    sp.add_argument("modules", nargs="+", help="plugin modules (the working directory first)")
    sp.set_defaults(func=cmd_check)

    sp = sub.add_parser("bench", help="print speed figures as JSON lines")
    sp.add_argument(
        "what",
        choices=("network", "train", "memory", "step", "actor", "heap"),
        help="step: a learning step's non-training work against its training, per --agents; "
        "actor: the entity actor's training step against the MLP actor's; "
        "heap: the actor bench with the allocator as it comes against freed memory kept",
    )
    sp.add_argument("--quick", action="store_true", help="shorter network and memory cases")
    sp.add_argument(
        "--steps", type=int, default=200, help="timed training (or, for step, run) steps"
    )
    sp.add_argument(
        "--agents", default="2", help="agents, e.g. 2 or 2,8 (paper: 2); for step e.g. 2,8,16"
    )
    sp.add_argument(
        "--threads", help="torch threads of the training step, e.g. 1 or 1,2 (default: as set)"
    )
    sp.add_argument(
        "--activation",
        choices=("gelu", "relu", "tanh"),
        default="gelu",
        help="the critic's hidden activation in the training step (paper: gelu)",
    )
    sp.add_argument(
        "--slots-per-step",
        default="1",
        help="step: channel slots per environment step, e.g. 1 or 1,8 (multi-hop D = 8: 8)",
    )
    sp.set_defaults(func=cmd_bench)

    sp = sub.add_parser("sweep", help="run every combination of a scenario's sweep grid and seeds")
    sp.add_argument("file", help="scenario YAML with a sweep section")
    sp.add_argument("--out", required=True, help="sweep directory (one run directory per run)")
    sp.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a dotted key")
    sp.add_argument("--workers", type=int, default=1, help="parallel runs (0: in this process)")
    sp.add_argument("--backend", choices=("local", "dask"), default="local")
    limit_args(sp)
    sp.add_argument(
        "--scheduler",
        help="Dask scheduler address, e.g. tcp://host:8786 (workers must see --out)",
    )
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=cmd_sweep)

    sp = sub.add_parser("report", help="figures and tables for a run or a sweep directory")
    sp.add_argument(
        "dir", nargs="+", help="a run or sweep directory, or several parts of one sweep"
    )
    sp.add_argument("--out", help="where to write (default: DIR/report; required for several)")
    sp.add_argument(
        "--baseline-episodes",
        type=int,
        default=BASELINE_EPISODES,
        help=f"episodes per baseline policy (default {BASELINE_EPISODES}; 0: no baselines)",
    )
    _evaluation_args(sp, "evaluate every run's final learners on this many noise-free episodes")
    sp.set_defaults(func=cmd_report)

    sp = sub.add_parser(
        "pack", help="copy a sweep's finished runs without learners and deliveries, to keep"
    )
    sp.add_argument("dir", help="the sweep directory")
    sp.add_argument("dest", help="a new directory for the packed sweep")
    _evaluation_args(sp, "evaluate each run's final learners on this many episodes first, kept")
    sp.add_argument("--quiet", action="store_true", help="no progress lines")
    sp.set_defaults(func=cmd_pack)

    sp = sub.add_parser(
        "diagnose", help="reward factors, action geometry and critic of spread-task learners"
    )
    sp.add_argument("dir", help="a run or sweep directory")
    sp.add_argument("--episodes", type=int, default=100, help="noise-free episodes per run")
    sp.add_argument("--csv", help="also write one row per run to this CSV file")
    sp.add_argument(
        "--by-step",
        metavar="FILE",
        help="also write the reward at each step of an episode, per run and per fixed "
        "baseline, to this CSV file, and its figure beside it (.png)",
    )
    sp.set_defaults(func=cmd_diagnose)
    return p


def _write_failure(exc: OSError) -> int | None:
    """One line for a write the filesystem refused (full, read-only, no permission); None
    for any other OSError (a bug, shown with its traceback)."""
    import errno

    where = f" writing {exc.filename}" if exc.filename else ""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        print(f"error: --out: no space left{where}; free some and resume", file=sys.stderr)
        return EXIT_NO_SPACE
    if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        print(f"error: --out: cannot write{where}: {exc.strerror}", file=sys.stderr)
        return EXIT_USER_ERROR
    return None


def _detach_stdout() -> None:
    """Point standard output at /dev/null, so that the interpreter's last flush at exit
    does not report the closed pipe a second time."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real file descriptor (captured in tests)
        pass


def _stdout_broken() -> bool:
    """Whether standard output is a pipe whose reader has gone (a broken pipe elsewhere, to
    a worker say, is a bug and keeps its traceback)."""
    try:
        sys.stdout.flush()
    except (BrokenPipeError, ValueError):
        return True
    try:  # unbuffered output has nothing left to flush: ask the pipe itself (POSIX)
        import select

        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    except (AttributeError, OSError, ValueError):
        return False


def main(argv: list[str] | None = None) -> int:
    try:
        try:
            args = parser().parse_args(argv)
            code = int(args.func(args) or 0)
        finally:  # what is still buffered (a short output, --help) meets a closed pipe here
            sys.stdout.flush()
        return code
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        if not _stdout_broken():
            raise
        _detach_stdout()
        return EXIT_BROKEN_PIPE
    except OSError as exc:
        code = _write_failure(exc)
        if code is None:
            raise
        return code
    except Exception as exc:
        from cosim.divergence import RunDiverged

        if not isinstance(exc, RunDiverged):
            raise
        print(str(exc), file=sys.stderr)
        return EXIT_DIVERGED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
