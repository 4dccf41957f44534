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
