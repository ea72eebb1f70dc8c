"""Kinematics of the pathology generators at three severities against the healthy walker (paper
appendix figure; exoplore/analysis/pathology_kinematics.py), from rollout.py run dirs such as the
pathology study's ``kinematics`` stage writes (launchers/pathology_study.sh).

    python tools/pathology_kinematics.py --healthy DIR NAME=DIR [NAME=DIR ...] [--out DIR]
    K=outputs/experiments/pathology_finetune/kinematics
    python tools/pathology_kinematics.py --healthy $K/healthy crouch=$K/crouch --out docs/figures/pathology

Writes ``DIR/pathology_kinematics.png`` (hip, knee, ankle flexion over the cycle; a row per
pathology, its severities by colour, the healthy walker dashed) and ``pathology_kinematics.csv``
(degrees per phase point), and prints one line per sample (severity, walked speed).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from exoplore.analysis.pathology_kinematics import kinematics_rows, plot_kinematics, read_rollout
from exoplore.tables import write_rows


def named_dir(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed; need NAME=DIR, e.g. crouch=<rollout dir>")
    return name, Path(path)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--healthy", type=Path, required=True, help="the healthy walker's rollout.py run dir")
    parser.add_argument("pathologies", type=named_dir, nargs="+", help="NAME=DIR, a rollout.py run dir each")
    parser.add_argument("--out", type=Path, default=Path("."))
    args = parser.parse_args()
    try:
        healthy = read_rollout(args.healthy)
        groups = {name: read_rollout(path) for name, path in args.pathologies}
    except (FileNotFoundError, ValueError) as err:
        raise SystemExit(str(err)) from None
    args.out.mkdir(parents=True, exist_ok=True)
    write_rows(args.out / "pathology_kinematics.csv", kinematics_rows(healthy, groups))
    png = plot_kinematics(healthy, groups, args.out / "pathology_kinematics.png")
    for name, samples in {"healthy": healthy, **groups}.items():
        for s in samples:
            severity = "-" if s["severity"] is None else f"{s['severity']:g}"
            print(f"{name}: severity {severity}, walked {s['speed']:.2f} m/s")
    print(f"wrote {png} and {args.out / 'pathology_kinematics.csv'}")


if __name__ == "__main__":
    main()
