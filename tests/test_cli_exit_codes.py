"""Exit codes of the CLI: internal errors (70), and the exceptions whose handling stays as it
was (library errors, Ctrl-C, broken pipe, SystemExit).
"""

from __future__ import annotations

import pytest

import mdpp_opt.readers
from mdpp_opt.cli import main
from mdpp_opt.errors import InstanceError
from tests.cli_support import PAPER, one_error_line

# --- internal errors: exit 70, one line, the traceback only with -v ---------------------------


def broken(exception: BaseException):
    def load(*args: object, **kwargs: object) -> None:
        raise exception

    return load


def test_an_unexpected_exception_is_one_line_and_exit_70(capsys, monkeypatch):
    monkeypatch.setattr(mdpp_opt.readers, "load_instance", broken(RuntimeError("boom\n  again")))
    assert main(["validate", PAPER]) == 70
    assert one_error_line(capsys) == (
        "error: internal error: RuntimeError: boom again (run with -v for details)"
    )


def test_verbose_shows_the_traceback_of_an_internal_error(capsys, monkeypatch):
    monkeypatch.setattr(mdpp_opt.readers, "load_instance", broken(RuntimeError("boom")))
    assert main(["validate", PAPER, "-v"]) == 70
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):")
    assert "in load" in err  # the frame that raised
    assert err.splitlines()[-1] == "error: internal error: RuntimeError: boom"


def test_an_internal_error_without_a_message_names_its_type(capsys, monkeypatch):
    monkeypatch.setattr(mdpp_opt.readers, "load_instance", broken(KeyError()))
    assert main(["validate", PAPER]) == 70
    assert one_error_line(capsys) == "error: internal error: KeyError (run with -v for details)"


@pytest.mark.parametrize(
    ("exception", "code", "err"),
    [
        (
            InstanceError("task 3 lies inside obstacle 1"),
            2,
            "error: task 3 lies inside obstacle 1\n",
        ),
        (KeyboardInterrupt(), 130, "interrupted: nothing written\n"),
        (BrokenPipeError(), 0, ""),
    ],
)
def test_library_errors_ctrl_c_and_broken_pipes_keep_their_handling(
    capsys, monkeypatch, exception, code, err
):
    monkeypatch.setattr(mdpp_opt.readers, "load_instance", broken(exception))
    assert main(["validate", PAPER]) == code
    assert capsys.readouterr().err == err


def test_system_exit_passes_through(monkeypatch):
    monkeypatch.setattr(mdpp_opt.readers, "load_instance", broken(SystemExit(5)))
    with pytest.raises(SystemExit) as stopped:
        main(["validate", PAPER])
    assert stopped.value.code == 5
