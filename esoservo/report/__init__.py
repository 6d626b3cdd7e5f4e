"""report: one interactive, self-contained HTML page (DIR/report.html) of an output folder of
`esoservo run`, `reproduce`, `tune` or `study`.

By job: folder (what the folder holds, read back: a run's columns with their units, metrics
and spec verdict; a tune's tuning.json; a study's runs.csv and stored points), figures (the
plotly figures: traces with zoom and hover, a study's metric against each factor, a tune's
trials), page (the HTML around them, written atomically), command (`esoservo report DIR`).

Why plotly: interactive figures (zoom, pan, hover) in plain HTML, with its JavaScript inlined
in the page (include_plotlyjs), so the report opens from a file, a mail or an archive with
no network and no server.
"""

from esoservo.report.folder import ReportError, read_folder
from esoservo.report.page import REPORT, write_report

__all__ = ["REPORT", "ReportError", "read_folder", "write_report"]
