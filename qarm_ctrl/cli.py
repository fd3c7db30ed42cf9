"""The ``qarm-ctrl`` command line.

``qarm-ctrl`` with no subcommand renders the paper-reproduction design report
(``qarm-ctrl report``); ``qarm-ctrl model`` prints the model summary.  A user's
mistake (a bad file, an unknown key, a bad value) prints one line on stderr and
exits with status 2 -- never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from qarm_ctrl.params import QuadArmParams


# The heavy stages (python-control, numba kernels) are imported where a command needs
# them, so that ``qarm-ctrl --help`` and ``--version`` answer at once.

__all__ = ["main", "model_summary", "trim_summary", "linearize_summary"]

PROG = "qarm-ctrl"


class UserError(Exception):
    """A mistake in the user's input: reported in one line, exit status 2."""


def model_summary(params: QuadArmParams, sources: dict[str, str] | None = None) -> str:
    """Plain-text summary of the vehicle model and its parameters.

    ``sources``: field name -> where a changed value came from (a file, ``--set``).
    """
    from qarm_ctrl.model.coupled import INPUT_NAMES
    from qarm_ctrl.params import describe

    lines = [
        "qarm_ctrl model: quadrotor + single-joint arm, exact coupled dynamics "
        "(Kane's method; 7 degrees of freedom, 14 states)",
        "  states : x y z phi theta psi vx vy vz wx wy wz q1 dq1",
        "  inputs : " + " ".join(INPUT_NAMES),
        "  outputs: the states, ee_x ee_y ee_z",
        "",
        "parameters (Table 2 of the reference paper unless marked otherwise):",
        describe(params, sources),
        "",
        f"total mass               {params.m_total:.4f} kg",
        f"rotor coefficients       {params.rotor_coefficients}: "
        f"k_T = {params.k_T:.4g} N s^2, k_Q = {params.k_Q:.4g} N m s^2",
        f"hover rotor speed        {params.hover_rotor_speed:.1f} rad/s "
        f"({params.hover_rotor_speed * 60 / (2 * math.pi):.0f} rpm)",
    ]
    return "\n".join(lines)


def _trim_dict(params: QuadArmParams, q1: float) -> dict:
    from qarm_ctrl.linear.trim import trim_arrays
    from qarm_ctrl.model.coupled import INPUT_NAMES

    _, inputs, outputs = trim_arrays(params, q1=q1)
    return {
        "q1": q1,
        "inputs": {name: float(v) for name, v in zip(INPUT_NAMES, inputs, strict=True)},
        "end_effector": dict(zip(("ee_x", "ee_y", "ee_z"), map(float, outputs[14:17]),
                                 strict=True)),
    }


def trim_summary(params: QuadArmParams, q1: float) -> str:
    """Plain-text hover trim at joint angle ``q1`` [rad]."""
    data = _trim_dict(params, q1)
    units = {"T": "N", "tau_j": "N m", "fe_x": "N", "fe_y": "N", "fe_z": "N"}
    lines = [f"hover trim (level, still, arm at q1 = {q1:.4f} rad = {math.degrees(q1):.1f} deg):"]
    scale = params.m_total * params.g
    for name, value in data["inputs"].items():
        value = 0.0 if abs(value) < 1e-12 * scale else value  # cos(-pi/2) round-off
        lines.append(f"  {name:<6} = {value: .6g} {units.get(name, 'N m')}")
    ee = data["end_effector"]
    lines.append("  end effector relative to the body origin: "
                 f"({ee['ee_x']:.4f}, {ee['ee_y']:.4f}, {ee['ee_z']:.4f}) m")
    return "\n".join(lines)


def _tf_dict(tf) -> dict:
    return {"num": [float(c) for c in tf.num[0][0]], "den": [float(c) for c in tf.den[0][0]],
            "input": tf.input_labels[0], "output": tf.output_labels[0]}


def linearize_summary(params: QuadArmParams, q1: float, as_json: bool) -> str:
    """G, G_n, Q, G_d per axis and the neglected couplings, as text or JSON."""
    from qarm_ctrl.linear.transfer import AXES, transfer_functions

    tfs = transfer_functions(params, q1=q1)
    if not as_json:
        lines = [tfs.summary(), ""]
        for axis in AXES:
            for label, d in (("G", tfs.G), ("G_n", tfs.G_n), ("Q", tfs.Q), ("G_d", tfs.G_d)):
                tf = d[axis]
                lines.append(f"  {label}[{axis}] ({tf.output_labels[0]} <- {tf.input_labels[0]}):"
                             f" num {list(map(float, tf.num[0][0]))}, "
                             f"den {list(map(float, tf.den[0][0]))}")
        return "\n".join(lines)
    data = {"q1": q1, "inertia": tfs.inertia, "nominal_inertia": tfs.nominal_inertia}
    for label in ("G", "G_n", "Q", "G_d"):
        data[label] = {axis: _tf_dict(getattr(tfs, label)[axis]) for axis in AXES}
    data["couplings"] = {k: {"size": c.size, "unit": c.unit, "description": c.description}
                         for k, c in tfs.couplings.items()}
    return json.dumps(data, indent=2)


def _angle(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return value


def _setting(text: str) -> tuple[str, object]:
    """``key=value`` with the value read as TOML (numbers, lists, strings)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    key, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip(), value


class _Progress:
    """A one-line progress bar on stderr (a terminal only) with the elapsed time and an
    estimate of the time left; called as ``progress(done, total)``."""

    def __init__(self, label: str) -> None:
        import time

        self.label = label
        self.shown = -1
        self.start = time.monotonic()

    def __call__(self, done: float, total: float) -> None:
        import time

        pct = int(100 * done / total) if total > 0 else 100
        if pct != self.shown and sys.stderr.isatty():
            elapsed = time.monotonic() - self.start
            eta = f", {elapsed * (total - done) / done:.0f} s left" if 0 < done < total else ""
            bar = "#" * (pct // 4)
            print(f"\r{self.label} [{bar:<25}] {pct:3d}% ({elapsed:.0f} s{eta})  ", end="",
                  file=sys.stderr, flush=True)
        self.shown = pct

    def done(self) -> None:
        if sys.stderr.isatty() and self.shown >= 0:
            print(file=sys.stderr)


# -- the design a command works on ------------------------------------------------------

def _design_prefixes() -> tuple[str, ...]:
    """The design's top-level keys and its tables' prefixes (``params.``, ``mpc.``, ...),
    from the design module itself, so a new table is settable with ``--set``."""
    from qarm_ctrl.design import _SECTIONS, _TOP

    return (*_TOP, *(f"{s}." for s in _SECTIONS))


def _is_design_key(key: str) -> bool:
    return any(key == p or (p.endswith(".") and key.startswith(p)) for p in _design_prefixes())


def _design(args: argparse.Namespace, *, default: str = "hover", scenario_keys: bool = False):
    """The design of a command: ``--design FILE`` (else the paper's ``default`` design),
    then ``--params FILE``, then the design keys of ``--set``.

    Returns ``(design, scenario_overrides, explicit)``: the ``--set`` keys that are not
    design keys (for ``simulate``), and whether the user changed the design at all.
    """
    from qarm_ctrl.design import Design
    from qarm_ctrl.params import QuadArmParams

    sets = list(getattr(args, "set", None) or [])
    design_sets = [(k, v) for k, v in sets if _is_design_key(k)]
    other = {k: v for k, v in sets if not _is_design_key(k)}
    if other and not scenario_keys:
        raise UserError(f"cannot set {next(iter(other))!r}: not a design key ("
                        + ", ".join(p + "*" if p.endswith(".") else p
                                    for p in _design_prefixes()) + ")")
    path = getattr(args, "design", None)
    explicit = bool(path or args.params or design_sets)
    design = Design.from_toml(path) if path else Design.paper(default)
    if args.params:
        design = design.replace(params=QuadArmParams.from_toml(args.params), source=args.params)
    if design_sets:
        design = design.replace(*[x for kv in design_sets for x in kv], source="--set")
    return design, other, explicit


def _output_dir(path: str | None, option: str = "--out") -> Path | None:
    """Check (and create) an output folder before any work starts.

    Raises
    ------
    UserError
        If the path names a file, or the folder cannot be created or written to.
    """
    if path is None:
        return None
    import os

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UserError(f"{option} {path!r} is a file; give a folder for the outputs")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{option} {path!r}: cannot create the folder "
                        f"({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise UserError(f"{option} {path!r}: the folder is not writable")
    return out


_RESULT_FORMATS = ("json", "csv", "npz")
#: Panels of ``simulate --plot``: position errors, attitude, the arm, the torque
#: commands and the rotor saturation flag.
_PLOT_SIGNALS = ("x", "y", "z", "phi", "theta", "psi", "q1", "tau_x_cmd", "tau_y_cmd",
                 "tau_z_cmd", "saturated")


def _formats(text: str) -> tuple[str, ...]:
    """``json,csv,npz`` or a subset."""
    chosen = tuple(dict.fromkeys(f.strip() for f in text.split(",") if f.strip()))
    bad = [f for f in chosen if f not in _RESULT_FORMATS]
    if bad or not chosen:
        raise argparse.ArgumentTypeError(
            f"{text!r}: a comma-separated list of {', '.join(_RESULT_FORMATS)}")
    return chosen


def _positive_seconds(text: str) -> float:
    value = _angle(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0 [s]: {text!r}")
    return value


def _metric_lines(metrics: dict) -> list[str]:
    from qarm_ctrl.simulation.result import METRIC_UNITS

    lines = []
    for k, v in metrics.items():
        unit = f" {METRIC_UNITS[k]}" if k in METRIC_UNITS and v is not None else ""
        value = f"{v:.6g}" if isinstance(v, float) else str(v)
        lines.append(f"  {k:<20} {value}{unit}")
    return lines


def _simulate(args: argparse.Namespace) -> tuple[str, int]:
    from qarm_ctrl.design import CONTROLLERS as VARIANTS  # the PID variants and "mpc"
    from qarm_ctrl.simulation import load_scenario

    _output_dir(args.out)
    scenario = load_scenario(args.scenario)
    design, overrides, _ = _design(
        args, default="force" if scenario.gains == "paper-force" else "hover",
        scenario_keys=True)
    controllers = [c.strip() for c in (args.controller or design.controller).split(",")]
    bad = [c for c in controllers if c not in VARIANTS]
    if bad or not all(controllers):
        raise UserError(f"unknown controller {', '.join(map(repr, bad or ['']))} in "
                        f"--controller; give one or more of {', '.join(VARIANTS)}, "
                        f"separated by commas")
    options = {"duration": args.duration, "engine": args.engine, "overrides": overrides}
    if args.output_dt is not None:
        options["output_dt"] = args.output_dt
    out = Path(args.out)
    runs = []
    for controller in dict.fromkeys(controllers):
        progress = _Progress(f"{scenario.name} / {controller}")
        result = design.simulate(scenario, controller=controller, progress=progress,
                                 **options)
        progress.done()
        runs.append((result, result.save(out, formats=args.format)))
    files = [p for _, paths in runs for p in paths]
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from qarm_ctrl.plots.time import time_history_plot

        results = [r for r, _ in runs]
        fig = time_history_plot(results, _PLOT_SIGNALS).figure
        stem = f"{scenario.name}_" + "_vs_".join(r.controller for r in results)
        png = out / f"{stem.replace('+', '-')}.png"
        fig.savefig(png, dpi=120)
        files.append(png)
    if args.json:
        entries = [{"controller": r.controller, "message": r.message, "metrics": r.metrics,
                    "files": [str(p) for p in paths]} for r, paths in runs]
        doc = dict(entries[0]) if len(entries) == 1 else {"runs": entries}
        doc.update(design=design.name, files=[str(p) for p in files])
        text = json.dumps(doc, indent=2)
    else:
        lines = []
        for r, _ in runs:
            lines.append(f"{scenario.name} with {r.controller}, design {design.name!r} "
                         f"({args.engine} engine): {r.message}")
            lines += _metric_lines(r.metrics)
        lines += [f"  wrote {p}" for p in files]
        text = "\n".join(lines)
    return text, (3 if any(r.meta.get("status") for r, _ in runs) else 0)


def _report(args: argparse.Namespace) -> str:
    from qarm_ctrl.report import build_report, stderr_progress

    design, _, explicit = _design(args)
    _output_dir(getattr(args, "out", None))
    result = build_report(getattr(args, "definition", None), out_dir=getattr(args, "out", None),
                          progress=stderr_progress, design=design if explicit else None)
    return (f"design report written ({result.pages} PDF pages, {result.elapsed:.1f} s):\n"
            f"  {result.html}\n  {result.pdf}\n  {result.json}")


def _reproduce(args: argparse.Namespace) -> str:
    from qarm_ctrl.design import Design
    from qarm_ctrl.simulation.reproduce import reproduce_table5

    design, _, _ = _design(args)
    paper = Design.paper("hover")
    if (design.gains, design.config) not in ((paper.gains, paper.config),
                                             (Design.paper("force").gains, paper.config)):
        changed = [k for k in design.keys() if k.startswith(("gains.", "config."))
                   and design.get(k) != paper.get(k)]
        raise UserError(
            f"reproduce flies the paper's controllers (Tables 3 and 4) on the design's "
            f"vehicle; design {design.name!r} changes {', '.join(changed[:4])}"
            f"{' ...' if len(changed) > 4 else ''}: to fly its own gains, use "
            f"qarm-ctrl compare designs/paper-hover.toml YOUR-DESIGN.toml")
    progress = _Progress("Table 5: both scenarios with the paper's controllers")
    rep = reproduce_table5(design.params, alternatives=not args.quick, progress=progress)
    progress.done()
    return rep.to_json() if args.json else rep.table()


def _gains_argument(text: str):
    """A gain preset name, or a TOML file of ControllerGains fields."""
    from qarm_ctrl.params import GAIN_PRESETS, ControllerGains, gains_preset

    if text in GAIN_PRESETS:
        return gains_preset(text)
    if text.endswith(".toml") or Path(text).is_file():
        return ControllerGains.from_toml(text)
    raise UserError(f"unknown gain preset {text!r}; available: {', '.join(GAIN_PRESETS)} "
                    "(or a .toml file of ControllerGains fields)")


def _angle_range(text: str) -> tuple[float, ...]:
    """``START:STOP:STEP`` in degrees, STOP included when on the grid: ``-180:180:15``."""
    parts = text.split(":")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START:STOP:STEP in degrees, e.g. -180:165:15; got {text!r}") from None
    if not all(math.isfinite(v) for v in (start, stop, step)) or step <= 0 or stop < start:
        raise argparse.ArgumentTypeError(
            f"{text!r}: need finite START <= STOP and STEP > 0 [deg]")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > 721:
        raise argparse.ArgumentTypeError(f"{text!r}: {n} angles; at most 721")
    return tuple(start + k * step for k in range(n))


def _margins(args: argparse.Namespace) -> str:
    import dataclasses

    from qarm_ctrl.controller.loops import ANALYSIS_POINTS

    design, _, _ = _design(args)
    if args.gains:
        design = design.replace(gains=_gains_argument(args.gains))
    if args.controller:
        design = design.replace(controller=args.controller)
    if design.controller == "mpc":  # the MPC's loop points: its wrench outputs
        from qarm_ctrl.mpc.analysis import POINTS as ANALYSIS_POINTS
    points = args.point or list(ANALYSIS_POINTS)
    unknown = [p for p in points if p not in ANALYSIS_POINTS]
    if unknown:
        raise UserError(f"unknown analysis point {unknown[0]!r}; available: "
                        f"{', '.join(ANALYSIS_POINTS)}")
    if args.derivative:
        design = design.replace(config=dataclasses.replace(design.config,
                                                           derivative=args.derivative))
    if args.q1_range is not None:
        design = design.replace(arm_angles_deg=args.q1_range)
        progress = _Progress(f"margins at {len(args.q1_range)} arm angles")
        check = design.check(points=points, progress=progress)
        progress.done()
        if args.json:
            return json.dumps(check.to_dict(), indent=2)
        return check.table()
    results = {p: design.margins(p, q1=args.q1) for p in points}
    if args.json:
        return json.dumps({p: m.to_dict() for p, m in results.items()}, indent=2)
    head = (f"loop-at-a-time margins, design {design.name!r}, controller {design.controller}, "
            f"derivative on the {design.config.derivative}, q1 = {args.q1:.4f} rad")
    return head + "\n\n" + "\n\n".join(f"[{p}]\n{m.table()}" for p, m in results.items())


def _design_command(args: argparse.Namespace) -> tuple[str, int]:
    from qarm_ctrl.design import Design

    if args.design_command == "new":
        source = args.from_
        if source in ("paper-hover", "paper-force"):
            design = Design.paper(source.removeprefix("paper-"))
        else:
            design = Design.from_toml(source)
        if args.set:
            design = design.replace(*[x for kv in args.set for x in kv])
        text = design.to_toml()
        if args.output is None:
            return text.rstrip("\n"), 0
        path = Path(args.output)
        if path.exists() and not args.force:
            raise UserError(f"{path} exists; use --force to overwrite it")
        if path.is_dir() or not path.parent.is_dir():
            raise UserError(f"cannot write {str(path)!r}: "
                            + ("it is a folder" if path.is_dir() else "no such folder "
                               f"{str(path.parent)!r}"))
        design.write_toml(path)
        return f"wrote {path} (design {design.name!r}; edit it, then: qarm-ctrl design check " \
               f"{path})", 0
    # check
    design = Design.from_toml(args.file)
    if args.set:
        design = design.replace(*[x for kv in args.set for x in kv])
    progress = _Progress(f"design {design.name!r}: {len(design.arm_angles_deg)} arm angles")
    result = design.check(progress=progress)
    progress.done()
    if args.json:
        return json.dumps(result.to_dict(), indent=2), (0 if result.passed else 1)
    head = [f"design {design.name!r}: {design.description}".rstrip(": "),
            f"  controller {design.controller}; derivative on the {design.config.derivative}; "
            f"Q order {design.config.q_order}; observer bandwidths g_1 {design.gains.g_1:g}, "
            f"g_2 {design.gains.g_2:g}, g_3 {design.gains.g_3:g} rad/s", ""]
    return "\n".join(head) + result.table(), (0 if result.passed else 1)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("qarm-ctrl")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        from qarm_ctrl import __version__

        return __version__


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Control-systems workbench for a quadrotor carrying a single-joint arm. "
        "With no subcommand: render the paper-reproduction design report (HTML + PDF) "
        "into reports/out.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {_version()}")
    design_options = argparse.ArgumentParser(add_help=False)
    design_options.add_argument(
        "--design", metavar="FILE", default=argparse.SUPPRESS,
        help="design file (TOML; see 'qarm-ctrl design new'); default: the paper's design")
    design_options.add_argument(
        "--params", metavar="FILE", default=argparse.SUPPRESS,
        help="TOML file of QuadArmParams fields (absent keys keep Table 2 values)")
    design_options.add_argument(
        "--set", action="append", type=_setting, metavar="KEY=VALUE", default=argparse.SUPPRESS,
        help="change a design key (gains.g_2=10, config.q_order=2, params.m_2=0.44)"
             "; for simulate also a scenario key (arm.q1=0)")
    for action in design_options._actions:  # the top level takes them too (no subcommand)
        parser._add_action(action)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    def command(name: str, **kw) -> argparse.ArgumentParser:
        return sub.add_parser(name, parents=[design_options], **kw)

    p_model = command(
        "model", help="print the model summary and parameters",
        description="Print the model summary and every parameter with unit and source.",
        epilog="example: qarm-ctrl model --json",
    )
    p_model.add_argument("--json", action="store_true", help="print the parameters as JSON")

    p_trim = command(
        "trim", help="hover trim: inputs that hold the vehicle level and still",
        description="Hover trim at a given arm angle: thrust, body torques and joint torque.",
        epilog="example: qarm-ctrl trim --q1 0   (arm pointing forward)",
    )
    p_trim.add_argument("--q1", type=_angle, default=-math.pi / 2, metavar="RAD",
                        help="joint angle in rad (default -pi/2: arm hanging)")
    p_trim.add_argument("--json", action="store_true", help="print the trim as JSON")

    p_lin = command(
        "linearize", help="transfer functions G, G_n, Q, G_d at hover and the couplings",
        description="Linearise about hover with the arm at q1 and print the observer design's "
        "transfer functions per axis and the couplings the per-axis picture neglects.",
        epilog="example: qarm-ctrl linearize --q1 0 --json",
    )
    p_lin.add_argument("--q1", type=_angle, default=-math.pi / 2, metavar="RAD",
                       help="joint angle in rad (default -pi/2: arm hanging)")
    p_lin.add_argument("--json", action="store_true", help="print as JSON")

    p_marg = command(
        "margins", help="gain, phase, delay and disk margins at every analysis point",
        description="Loop-at-a-time margins at each analysis point (T, tau_x, tau_y, tau_z, "
        "ax, ay, az) with every other loop closed.",
        epilog="example: qarm-ctrl margins --design designs/paper-hover.toml --set gains.g_2=10 "
        "--point tau_y --json",
    )
    p_marg.add_argument("--controller", default=None,
                        help="baseline, dob, feedforward or dob+feedforward (default: the "
                             "design's)")
    p_marg.add_argument("--gains", default=None, metavar="PRESET|FILE",
                        help="gain preset (paper-hover: Table 3, paper-force: Table 4) or a "
                             "TOML file of gains (default: the design's)")
    p_marg.add_argument("--derivative", default=None, choices=["error", "measurement"],
                        help="attitude-PID derivative placement (default: the design's)")
    p_marg.add_argument("--point", action="append", metavar="POINT",
                        help="analysis point (repeatable; default all)")
    p_marg.add_argument("--q1", type=_angle, default=-math.pi / 2, metavar="RAD",
                        help="arm angle of the linearisation (default -pi/2)")
    p_marg.add_argument("--q1-range", type=_angle_range, default=None,
                        metavar="START:STOP:STEP",
                        help="sweep the arm angle [deg] instead: each requirement's worst "
                             "value over the range and where it binds (e.g. -180:165:15)")
    p_marg.add_argument("--json", action="store_true", help="print as JSON")

    p_sim = command(
        "simulate", help="nonlinear closed-loop simulation of a scenario",
        description="Simulate a scenario on the full nonlinear model; writes histories "
        "(JSON, CSV, npz) and metrics to --out, optionally a plot. Without --design the "
        "paper's design for the scenario (hover-arm: Table 3, force-track: Table 4).",
        epilog="example: qarm-ctrl simulate hover-arm --controller dob --set arm.ddq1=0.01 "
        "--set gains.g_2=10 --duration 60 --plot;  qarm-ctrl simulate hover-arm "
        "--controller baseline,dob --plot --format csv",
    )
    p_sim.add_argument("scenario", help="hover-arm, force-track, position-step, torque-step "
                       "or a scenario .toml file")
    p_sim.add_argument("--controller", default=None,
                       help="baseline, dob, feedforward or dob+feedforward, or several "
                            "separated by commas (overlaid by --plot; default: the design's)")
    p_sim.add_argument("--duration", type=_angle, metavar="S", help="override the duration [s]")
    p_sim.add_argument("--engine", default="fast", choices=["fast", "python-control"])
    p_sim.add_argument("--out", default="reports/out/simulations", metavar="DIR",
                       help="output directory (default reports/out/simulations)")
    p_sim.add_argument("--format", type=_formats, default=_RESULT_FORMATS, metavar="FMT",
                       help="files to write: json, csv, npz or a comma-separated subset "
                            "(default all three)")
    p_sim.add_argument("--output-dt", type=_positive_seconds, default=None, metavar="S",
                       help="spacing of the saved samples [s] (default 0.02)")
    p_sim.add_argument("--plot", action="store_true",
                       help="also write a PNG of the histories (every controller overlaid)")
    p_sim.add_argument("--json", action="store_true", help="print the metrics as JSON")

    p_rep = command(
        "reproduce", help="the paper's Table 5 side by side with this model, and its claims",
        description="Run both scenarios with the paper's controllers and print every Table 5 "
        "entry (paper vs model) and every claim of the text with its verdict.",
        epilog="example: qarm-ctrl reproduce --json > table5.json",
    )
    p_rep.add_argument("--json", action="store_true", help="print as JSON")
    p_rep.add_argument("--quick", action="store_true",
                       help="skip the reruns under the paper's open choices")

    p_report = command(
        "report", help="render the HTML + PDF design report (the default command)",
        description="Render a design report: a self-contained HTML file and a PDF of the same "
        "content. With no REPORT.toml: the paper-reproduction report.",
        epilog="example: qarm-ctrl report reports/paper-reproduction.toml --out /tmp/report",
    )
    p_report.add_argument("definition", nargs="?", metavar="REPORT.toml",
                          help="report definition (default: the paper-reproduction report)")
    p_report.add_argument("--out", metavar="DIR", default=None,
                          help="output folder (default reports/out)")

    p_design = sub.add_parser(
        "design", help="write a design file, or check one against its requirements",
        description="Design files: 'new' writes a commented template to start from; 'check' "
        "judges every requirement at every analysis point over the design's arm angles "
        "(exit status 1 when one fails: usable in a CI of your own).",
        epilog="example: qarm-ctrl design new --from paper-hover -o my.toml && "
        "qarm-ctrl design check my.toml",
    )
    dsub = p_design.add_subparsers(dest="design_command", metavar="ACTION", required=True)
    p_new = dsub.add_parser(
        "new", help="write a commented design file",
        description="Write a commented design file (every key with its unit and meaning).",
        epilog="example: qarm-ctrl design new --from paper-force --set gains.g_2=10 -o f.toml",
    )
    p_new.add_argument("--from", dest="from_", default="paper-hover", metavar="SOURCE",
                       help="paper-hover (default), paper-force or a design file")
    p_new.add_argument("-o", "--output", metavar="FILE", default=None,
                       help="file to write (default: print to stdout)")
    p_new.add_argument("--force", action="store_true", help="overwrite an existing file")
    p_new.add_argument("--set", action="append", type=_setting, metavar="KEY=VALUE",
                       help="change a design key, e.g. gains.g_2=10")
    p_check = dsub.add_parser(
        "check", help="judge a design's requirements over its arm angles",
        description="Print the design and each requirement's verdict at every analysis point, "
        "worst case over the design's arm angles and where it binds; exit 1 if one fails.",
        epilog="example: qarm-ctrl design check designs/paper-hover.toml --json",
    )
    p_check.add_argument("file", metavar="DESIGN.toml")
    p_check.add_argument("--set", action="append", type=_setting, metavar="KEY=VALUE",
                         help="change a design key first, e.g. gains.g_2=10")
    p_check.add_argument("--json", action="store_true", help="print as JSON")

    for module in _SUBCOMMAND_MODULES.values():  # light: no numpy until run
        importlib.import_module(module).add_parser(sub, design_options)
    return parser


#: Subcommands that live with their subpackage: each module has
#: ``add_parser(subparsers, design_options)`` and ``run(args) -> (text, exit status)``.
_SUBCOMMAND_MODULES = {
    "campaign": "qarm_ctrl.campaign.cli",
    "explore": "qarm_ctrl.explore.cli",
    "tune": "qarm_ctrl.tuning.cli",
    "compare": "qarm_ctrl.tuning.compare_cli",
    "realism": "qarm_ctrl.realism_cli",
}


def _run(args: argparse.Namespace) -> tuple[str, int]:
    for name in ("params", "design", "set"):
        if not hasattr(args, name):
            setattr(args, name, None)
    try:
        if args.command == "design":
            return _design_command(args)
        if args.command in _SUBCOMMAND_MODULES:
            return importlib.import_module(_SUBCOMMAND_MODULES[args.command]).run(args)
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "reproduce":
            return _reproduce(args), 0
        if args.command == "margins":
            return _margins(args), 0
        if args.command in ("report", None):
            return _report(args), 0
        return _run_static(args), 0
    except ValueError as exc:  # a user's mistake reaching the library's validation
        raise UserError(str(exc)) from None


def _run_static(args: argparse.Namespace) -> str:
    design = _design(args)[0]
    params = design.params
    if args.command == "model":
        if args.json:
            return json.dumps(params.to_dict(), indent=2)
        sources = {k: design.source_of(f"params.{k}") for k in params.to_dict()}
        return model_summary(params, sources) + "\n\n" + trim_summary(params, -math.pi / 2)
    if args.command == "trim":
        if args.json:
            return json.dumps(_trim_dict(params, args.q1), indent=2)
        return trim_summary(params, args.q1)
    if args.command == "linearize":
        return linearize_summary(params, args.q1, args.json)
    raise AssertionError(f"unhandled command {args.command!r}")  # pragma: no cover


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``qarm-ctrl`` console script; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        text, status = _run(args)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Every writer of the package renders into temporary files and renames them
        # only when complete, so the previous outputs are intact.
        print(f"\n{PROG}: interrupted; earlier outputs are left as they were",
              file=sys.stderr)
        return 130
    try:
        print(text)
    except BrokenPipeError:  # e.g. piped into `head`: not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
