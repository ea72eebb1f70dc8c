"""exoplore.apps.cli.task: a root script's main from its app's checks and work, on a tiny config."""

from __future__ import annotations

import sys

import pytest

from exoplore.apps.cli import task
from exoplore.config import ConfigError


@pytest.fixture
def script(tmp_path, monkeypatch):
    """A root script's path beside its conf/ (a: 1), run with the given command line."""
    from hydra.core.global_hydra import GlobalHydra

    (tmp_path / "conf").mkdir()
    (tmp_path / "conf" / "tiny.yaml").write_text("a: 1\n")
    monkeypatch.chdir(tmp_path)

    def argv(*overrides):
        monkeypatch.setattr(sys, "argv", ["tiny.py", f"hydra.run.dir={tmp_path / 'run'}", *overrides])
        return str(tmp_path / "tiny.py")

    yield argv
    GlobalHydra.instance().clear()


def checked_a(cfg):
    if cfg.a < 0:
        raise ConfigError(f"a={cfg.a} is not allowed; allowed: >= 0")
    return int(cfg.a)


def test_main_returns_the_work_on_what_the_checks_made(script):
    seen = []

    def work(cfg, a):
        seen.append((cfg.a, a))
        return {"a_plus_one": a + 1}

    main = task(script("a=2"), "tiny", checked_a, work)
    assert main() == {"a_plus_one": 3}
    assert seen == [(2, 2)]  # once: the pre-check runs the checks only


def test_a_bad_input_is_one_line_before_the_work(script, capsys):
    def work(cfg, a):
        raise AssertionError("the work ran on a refused input")

    main = task(script("a=-1"), "tiny", checked_a, work)
    with pytest.raises(SystemExit, match=r"^error: a=-1 is not allowed; allowed: >= 0$"):
        main()


def test_a_config_error_of_the_work_is_one_line(script):
    def work(cfg, a):
        raise ConfigError("late: found by the work")

    with pytest.raises(SystemExit, match="^error: late: found by the work$"):
        task(script(), "tiny", checked_a, work)()


def test_help_runs_no_task(script, monkeypatch, capsys):
    main = task(script(), "tiny", checked_a, lambda cfg, a: pytest.fail("ran"))
    monkeypatch.setattr(sys, "argv", ["tiny.py", "--help"])
    with pytest.raises(SystemExit) as exit_:
        main()
    assert exit_.value.code in (0, None) and "a: 1" in capsys.readouterr().out
