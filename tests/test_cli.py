"""The command line's contract: subcommands exist, bad usage exits 2 with a message."""

from sheepdog.cli import main


def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    assert "demo" in capsys.readouterr().out


def test_unknown_command_exits_two():
    assert main(["frobnicate"]) == 2
