"""The ``uavlab`` command: ``list`` and ``run`` (``sweep`` when installed).

Exit codes: 0 success, 2 bad configuration or usage (one line on stderr,
naming the field), 3 the simulation diverged and was stopped.
"""

from __future__ import annotations

import argparse
import sys

from uavlab.config import ConfigError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like a bad config
        sys.stderr.write(f"uavlab: error: {message}\n")
        raise SystemExit(2)


def add_run_options(p: argparse.ArgumentParser) -> None:
    """Options shared by ``run`` and ``sweep``."""
    p.add_argument("--config", metavar="FILE",
                   help="YAML file with configuration values")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override one value, dotted keys (repeatable)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds")


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavlab",
                     description="Quadrotor navigation lab on Drake.")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    sub.add_parser("list", help="list the scenarios")
    run = sub.add_parser("run", help="run one scenario")
    run.add_argument("scenario")
    add_run_options(run)
    run.add_argument("--seed", type=int, metavar="N", help="random seed")
    run.add_argument("--out", metavar="DIR", help="output folder")
    run.add_argument("--no-plots", action="store_true", help="skip plots")
    run.add_argument("--no-replay", action="store_true",
                     help="skip the HTML replay")
    run.add_argument("--live", action="store_true",
                     help="pace at real time and serve a Meshcat page")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    try:
        from uavlab import sweep
    except ImportError:
        sweep = None
    if sweep is not None and hasattr(sweep, "add_parser"):
        sweep.add_parser(sub)
    return parser


def _list() -> int:
    from uavlab.runner import discover

    for name, scenario in discover().items():
        if isinstance(scenario, Exception):
            first = str(scenario).splitlines()[0] if str(scenario) else ""
            print(f"{name:20s} (cannot be imported: "
                  f"{type(scenario).__name__}: {first})")
        else:
            print(f"{name:20s} {scenario.description}")
    return 0


def _run(args) -> int:
    from uavlab.runner import format_metrics, run_scenario

    result = run_scenario(
        args.scenario, config_path=args.config, overrides=args.overrides,
        seed=args.seed, duration=args.duration, out=args.out,
        plots=not args.no_plots, replay=not args.no_replay, live=args.live,
        quiet=args.quiet)
    if result.diverged:
        sys.stderr.write(
            f"uavlab: simulation stopped, diverged {result.diverged}; "
            f"partial log in {result.out_dir}\n")
        return 3
    print(format_metrics(result.metrics))
    print(f"wrote {result.out_dir}")
    return 0


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            return _list()
        if args.command == "run":
            return _run(args)
        if args.command == "sweep":
            return args.func(args)
    except ConfigError as e:
        sys.stderr.write(f"uavlab: error: {e}\n")
        return 2
    parser.print_help()
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
