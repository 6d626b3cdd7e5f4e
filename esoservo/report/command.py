"""`esoservo report DIR`: DIR/report.html of an output folder (esoservo/report/page.py)."""
from __future__ import annotations


def command(args) -> int:
    """The handler of `esoservo report` (esoservo/cli.py); a folder that holds no output is a
    ReportError, one line and exit 2 (esoservo.runs.commandline.handle)."""
    from esoservo.report.page import write_report
    path = write_report(args.folder)
    print(f"wrote {path}")
    return 0
