"""Argument errors: one line naming the sub-command that refused them and its own ``--help``."""

from __future__ import annotations

import pytest

from backend.cli.main import main


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["serve", "--bogus"], "vergecal serve: error: unrecognized arguments: --bogus"),
        (["store", "gc", "--bogus"], "vergecal store gc: error: unrecognized arguments: --bogus"),
        (["serve", "--port", "1", "x"], "vergecal serve: error: unrecognized arguments: x"),
        (["store"], "vergecal store: error: the following arguments are required: COMMAND"),
        (["bogus"], "vergecal: error: argument COMMAND: invalid choice: 'bogus'"),
    ],
)
def test_an_argument_error_points_to_the_help_of_its_sub_command(
    argv: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as refused:
        main(argv)
    assert refused.value.code == 2
    err = capsys.readouterr().err
    prog = expected.split(": error:")[0]
    assert err.startswith(expected) and err.endswith(f" (see {prog} --help)\n")
    assert err.count("\n") == 1
