"""`sheepdog robot`: a fault exits 1 and latches across runs until an operator resets it."""

from __future__ import annotations

import re

from sheepdog.cli import main


def test_fault_latches_across_runs_until_operator_reset(example_path, tmp_path, capsys):
    stop = tmp_path / "stop.json"
    text = example_path.read_text()
    # every stroke leaves the envelope (z at most 3 cm: the approach is higher), so the
    # guard refuses each one; the loop's third refusal in a row stops the cell
    text = text.replace("z = [0.004, 0.12]", "z = [0.004, 0.03]")
    text = re.sub(r'latch_file = ""', f'latch_file = "{stop}"', text)
    cfg = tmp_path / "cell.toml"
    cfg.write_text(text)

    assert main(["robot", "--config", str(cfg), "--cycles", "6"]) == 1
    err = capsys.readouterr().err
    assert "STOPPED" in err and "refused" in err and "envelope" in err
    assert stop.exists()

    assert main(["robot", "--config", str(cfg), "--cycles", "1"]) == 1
    assert "the cell is stopped" in capsys.readouterr().err

    assert main(["robot", "--config", str(cfg), "--reset-stop", "ada"]) == 1
    assert "acknowledgement" in capsys.readouterr().err
    assert stop.exists()

    assert main(["robot", "--config", str(cfg), "--reset-stop", "ada", "--confirm-cell-clear"]) == 0
    assert "cleared by ada" in capsys.readouterr().out
    assert not stop.exists()


def test_a_camera_without_a_frame_stops_the_cell_and_the_report_names_it(
    example_path, tmp_path, capsys
):
    """The only frame cannot be decoded: the first observation fails, the stop latches with
    the camera's message (in the latch file too), and the report is still written."""
    import json

    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "frame_000.png").write_bytes(b"\x89PNG\r\n\x1a\n not an image")
    stop, report = tmp_path / "stop.json", tmp_path / "r.json"
    text = example_path.read_text()
    text = text.replace('source = "twin"', 'source = "directory"')
    text = text.replace('path = ""', f"path = {json.dumps(str(frames))}")
    text = text.replace(
        "# H_table_pixel = [[...], [...], [...]]",
        "H_table_pixel = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]",
    )
    text = re.sub(r'latch_file = ""', f'latch_file = "{stop}"', text)
    cfg = tmp_path / "cell.toml"
    cfg.write_text(text)

    assert main(["robot", "--config", str(cfg), "--report", str(report)]) == 1
    err = capsys.readouterr().err
    assert "STOPPED: CameraFault: cannot decode image" in err and "Traceback" not in err
    row = json.loads(report.read_text())
    assert row["stopped"].startswith("CameraFault: cannot decode image")
    assert row["actions"] == 0 and row["action_trace"] == [] and row["success"] is False
    assert row["finished"] is None and row["stop_reason"] == f"stopped: {row['stopped']}"
    assert "cannot decode image" in stop.read_text()
