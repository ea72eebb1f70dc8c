"""Run app scripts on several command lines in one process, as separate runs would (bad-input tests).

    python tests/app_cases.py CASES.json OUT.json     # CASES: [[script, [arg, ...]], ...]

Why: a bad input fails in well under a second, but each fresh process first imports torch and
the apps (2-8 s on 2 busy cores); importing once keeps tests/test_bad_inputs.py fast.
Each case runs the script as ``__main__`` (runpy) with its own ``sys.argv``, stdout and stderr,
and exits the way the interpreter would: ``SystemExit(str)`` prints the string and gives 1, an
uncaught exception prints its traceback and gives 1. OUT gets one {code, stdout, stderr} per case.
"""

from __future__ import annotations

import io
import json
import runpy
import sys
import traceback
from contextlib import redirect_stderr, redirect_stdout


def exit_code(err: SystemExit) -> int:
    """What the interpreter makes of ``SystemExit``: None -> 0, an int -> it, else print -> 1."""
    if err.code is None:
        return 0
    if isinstance(err.code, int):
        return err.code
    print(err.code, file=sys.stderr)
    return 1


def run_case(script: str, argv: list[str]) -> dict:
    from hydra.core.global_hydra import GlobalHydra

    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        sys.argv = [script, *argv]
        try:
            runpy.run_path(script, run_name="__main__")
            code = 0
        except SystemExit as exc:
            code = exit_code(exc)
        except BaseException:  # what an uncaught exception would print
            traceback.print_exc()
            code = 1
    GlobalHydra.instance().clear()  # hydra.main leaves it initialised; the next run starts afresh
    return {"code": code, "stdout": out.getvalue(), "stderr": err.getvalue()}


def main() -> None:
    cases_path, out_path = sys.argv[1:3]  # before the cases replace sys.argv
    with open(cases_path) as fh:
        cases = json.load(fh)
    results = [run_case(script, list(argv)) for script, argv in cases]
    with open(out_path, "w") as fh:
        json.dump(results, fh)


if __name__ == "__main__":
    main()
