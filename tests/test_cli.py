"""The qarm-ctrl command line: the main job, subcommands, JSON, and user mistakes."""

import json
import subprocess
import sys

import pytest

from qarm_ctrl.cli import main


def test_main_job_renders_the_default_report(monkeypatch, capsys, tmp_path):
    # The real build is tested in test_report.py; here: the wiring.
    import qarm_ctrl.report as report

    calls = []

    class Out:
        html, pdf, json, pages, elapsed = tmp_path / "r.html", tmp_path / "r.pdf", "j", 3, 1.0

    def fake(definition, *, out_dir, progress, design):
        calls.append((definition, out_dir))
        assert design is None  # the paper-reproduction report, unchanged
        return Out()

    monkeypatch.setattr(report, "build_report", fake)
    assert main([]) == 0
    assert calls == [(None, None)] and "r.html" in capsys.readouterr().out
    assert main(["report", "my.toml", "--out", "d"]) == 0
    assert calls[-1] == ("my.toml", "d")


def test_version_and_design_keys_on_every_command(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and "qarm-ctrl 0." in capsys.readouterr().out
    assert main(["model", "--json", "--set", "params.m_2=0.44"]) == 0
    assert json.loads(capsys.readouterr().out)["m_2"] == 0.44
    assert main(["margins", "--point", "tau_y", "--json"]) == 0
    base = json.loads(capsys.readouterr().out)["tau_y"]
    assert main(["margins", "--point", "tau_y", "--json", "--set", "gains.g_2=10"]) == 0
    fast = json.loads(capsys.readouterr().out)["tau_y"]
    assert fast["phase_margin"] != base["phase_margin"]
    gains = tmp_path / "g.toml"
    gains.write_text("g_2 = 10.0\n")
    assert main(["margins", "--point", "tau_y", "--json", "--gains", str(gains)]) == 0
    assert json.loads(capsys.readouterr().out)["tau_y"] == fast
    design = tmp_path / "d.toml"
    design.write_text("[gains]\ng_2 = 10.0\n")
    assert main(["margins", "--point", "tau_y", "--json", "--design", str(design)]) == 0
    assert json.loads(capsys.readouterr().out)["tau_y"] == fast
    assert main(["trim", "--set", "gains.kp_tehta=1"]) == 2
    assert "unknown key 'gains.kp_tehta'" in capsys.readouterr().err
    assert main(["trim", "--set", "arm.q1=1"]) == 2
    assert "not a design key" in capsys.readouterr().err


def test_model_prints_summary_and_trim(capsys):
    assert main(["model"]) == 0
    out = capsys.readouterr().out
    assert "Kane's method" in out and "Table 2" in out
    assert "hover trim" in out and "T      =  16.471 N" in out


def test_trim_json_is_the_hand_statics(capsys):
    assert main(["trim", "--q1", "0", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["inputs"]["tau_j"] == pytest.approx(0.22 * 9.81 * 0.2)
    assert data["inputs"]["tau_y"] == pytest.approx(-0.22 * 9.81 * 0.2)


def test_model_json_round_trips_the_parameters(capsys):
    assert main(["model", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["m_q"] == 1.44


def test_linearize_prints_transfer_functions(capsys):
    assert main(["linearize"]) == 0
    assert "G[pitch] (theta <- tau_y)" in capsys.readouterr().out
    assert main(["linearize", "--q1", "0", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["G"]["pitch"]["den"] == [1.0, 0.0, 0.0]
    assert data["couplings"]["thrust->pitch"]["size"] > 0


@pytest.mark.parametrize("command", ["model", "trim", "linearize", "margins", "simulate",
                                     "reproduce", "report", "design"])
def test_every_subcommand_has_help_with_an_example(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert "example: qarm-ctrl" in capsys.readouterr().out


@pytest.mark.parametrize("content, message", [
    ("m_q = -1\n", "QuadArmParams.m_q = -1.0: must be > 0"),
    ("mass = 2\n", "unknown QuadArmParams key 'mass'"),
    ("m_q = \n", "not valid TOML"),
])
def test_bad_parameter_files_give_one_line_and_status_2(tmp_path, content, message):
    path = tmp_path / "p.toml"
    path.write_text(content)
    proc = subprocess.run([sys.executable, "-m", "qarm_ctrl", "trim", "--params", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr


def test_missing_file_and_bad_number(tmp_path, capsys):
    assert main(["--params", str(tmp_path / "nope.toml")]) == 2
    assert "cannot read QuadArmParams file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["trim", "--q1", "nan"])
    assert exc.value.code == 2


def test_simulate_writes_histories_and_metrics(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "torque-step", "--controller", "dob", "--duration", "1",
                 "--set", "disturbance.torque=[0, 0.02, 0]", "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["message"] == "completed" and data["metrics"]["max_abs_pitch_deg"] > 0
    assert {p.split(".")[-1] for p in data["files"]} == {"json", "csv", "npz"}
    assert (out / "torque-step_dob.npz").exists()


def test_simulate_overlays_controllers_and_chooses_formats_and_spacing(tmp_path):
    """Through the console script: two controllers in one run, only the CSV, samples
    every 0.05 s, one PNG with both overlaid, metrics printed with their units."""
    out = tmp_path / "sim"
    proc = subprocess.run(
        [sys.executable, "-m", "qarm_ctrl", "simulate", "torque-step", "--controller",
         "baseline,dob", "--duration", "1", "--format", "csv", "--output-dt", "0.05",
         "--plot", "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "torque-step_baseline.csv", "torque-step_baseline_vs_dob.png", "torque-step_dob.csv"]
    rows = (out / "torque-step_dob.csv").read_text().splitlines()
    assert rows[0].startswith("t [s],") and len(rows) == 1 + 21      # 0, 0.05, ..., 1
    assert "rms_x_error" in proc.stdout and " m\n" in proc.stdout
    assert "max_abs_pitch_deg" in proc.stdout and " deg\n" in proc.stdout
    assert "with baseline" in proc.stdout and "with dob" in proc.stdout


@pytest.mark.parametrize("argv, message", [
    (["--format", "xml"], "a comma-separated list of json, csv, npz"),
    (["--output-dt", "0"], "must be > 0 [s]"),
    (["--controller", "dob,pid"], "unknown controller 'pid'"),
])
def test_simulate_options_refuse_bad_values(argv, message, capsys, tmp_path):
    try:
        status = main(["simulate", "torque-step", *argv, "--out", str(tmp_path)])
    except SystemExit as exc:          # argparse's own refusal (usage, then the error)
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2 and "Traceback" not in err
    assert message in err.strip().splitlines()[-1]


def test_simulate_divergence_keeps_histories_and_exits_3(tmp_path, capsys):
    out = tmp_path / "sim"
    status = main(["simulate", "torque-step", "--controller", "baseline", "--duration", "5",
                   "--set", "disturbance.torque=[0, 50, 0]", "--out", str(out)])
    assert status == 3
    text = capsys.readouterr().out
    assert "diverged at t =" in text and (out / "torque-step_baseline.csv").exists()


@pytest.mark.parametrize("argv, message", [
    (["simulate", "hovr"], "unknown scenario 'hovr'; available: contact-push, force-track"),
    (["simulate", "hover-arm", "--controller", "pid"], "unknown controller 'pid'"),
    (["simulate", "hover-arm", "--set", "arm.qq=1"], "cannot set 'arm.qq'"),
    (["margins", "--point", "tau_q"], "unknown analysis point 'tau_q'"),
    (["margins", "--gains", "table-9"], "unknown gain preset 'table-9'"),
])
def test_user_mistakes_in_the_new_subcommands(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_margins_json(capsys):
    assert main(["margins", "--point", "tau_y", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["tau_y"]["stable"] is True and data["tau_y"]["phase_margin"]


def test_margins_over_an_arm_range(capsys):
    assert main(["margins", "--point", "tau_y", "--q1-range", "60:120:30", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    worst = {w["requirement"]: w for w in data["worst"]}
    assert worst["phase_margin"]["q1_deg"] == pytest.approx(90.0)    # the arm up binds
    assert not worst["phase_margin"]["passed"] and worst["phase_margin"]["value"] < 45
    assert data["design"]["arm_angles_deg"] == [60.0, 90.0, 120.0]
    with pytest.raises(SystemExit):
        main(["margins", "--q1-range", "10:0:5"])
    assert "START <= STOP" in capsys.readouterr().err


def test_reproduce_refuses_a_design_with_its_own_gains(capsys):
    """reproduce flies the paper's controllers on the design's vehicle: a design with
    other gains is refused with one line naming what changed (no silent default)."""
    assert main(["reproduce", "--quick", "--set", "gains.g_2=10"]) == 2
    err = capsys.readouterr().err
    assert "changes gains.g_2" in err and "qarm-ctrl compare" in err
    assert len(err.strip().splitlines()) == 1


def test_set_takes_every_table_of_a_design(capsys, tmp_path):
    """``--set`` takes the keys of every design table (the prefixes come from the design
    module): mpc.*, digital.*, sensors.*, estimators.*; a scenario key is still refused
    by a command without scenario keys, with the tables listed."""
    import math
    from pathlib import Path

    from qarm_ctrl.design import Design

    root = Path(__file__).resolve().parents[1]
    mpc = str(root / "designs" / "mpc-hover.toml")
    assert main(["margins", "--design", mpc, "--point", "tau_y", "--json",
                 "--set", "mpc.horizon=10"]) == 0
    got = json.loads(capsys.readouterr().out)["tau_y"]
    want = Design.from_toml(mpc).replace("mpc.horizon", 10).margins("tau_y", -math.pi / 2)
    assert got["phase_margin"] == pytest.approx(list(want.phase_margin), rel=1e-9)
    assert main(["margins", "--point", "tau_z", "--json", "--set",
                 "digital.attitude_rate=500", "--set", "digital.position_rate=500"]) == 0
    sampled = json.loads(capsys.readouterr().out)["tau_z"]
    want = Design.paper("hover").replace("digital.attitude_rate", 500.0,
                                         "digital.position_rate", 500.0).margins(
        "tau_z", -math.pi / 2)
    assert sampled["phase_margin"] == pytest.approx(list(want.phase_margin), rel=1e-9)
    assert main(["trim", "--set", "sensors.gyro.noise_density=-1"]) == 2
    assert "sensors.gyro.noise_density = -1" in capsys.readouterr().err
    assert main(["trim", "--set", "arm.q1=1"]) == 2
    assert "mpc.*" in capsys.readouterr().err
