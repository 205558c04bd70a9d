"""Plain-text and Markdown tables of gains and metrics (what the commands print and the reports
hold)."""

from __future__ import annotations

from collections.abc import Sequence

# (metric key, column header, format) of the comparison tables.
TABLE_METRICS = (
    ("settling_time_tracking", "settle track [s]", "{:.3f}"),
    ("settling_time_velocity", "settle vel [s]", "{:.3f}"),
    ("peak_torque", "peak tau [N m]", "{:.3f}"),
    ("itae_position", "ITAE pos [m s^2]", "{:.4g}"),
    ("itae_heading", "ITAE head [rad s^2]", "{:.4g}"),
    ("energy", "energy [N^2 m^2 s]", "{:.4g}"),
    ("cost", "cost", "{:.4g}"),
)


def metrics_table(rows: Sequence[tuple[str, str, dict]], extra: Sequence[tuple] = ()) -> str:
    """A plain-text table of ``(label, scenario, {metric: value})`` rows (TABLE_METRICS columns,
    then the ``extra`` ones in the same (key, header, format) form; a diverged run is marked, a
    value None, not finite or missing shows as ``-``)."""
    columns = (*TABLE_METRICS, *extra)
    header = ["gains", "scenario", *(h for _, h, _ in columns)]
    body = []
    for label, scenario, m in rows:
        cells = [label, scenario + (" (diverged)" if m.get("diverged") else "")]
        cells += ["-" if m.get(key) is None else fmt.format(m[key]) for key, _, fmt in columns]
        body.append(cells)
    return text_table(header, body, left=2)


def gains_table(rows: Sequence[tuple[str, dict]]) -> str:
    """A plain-text table of ``(label, {gain: value})`` rows, one column per gain."""
    names = list(rows[0][1])
    header = ["gains", *names]
    body = [[label, *(f"{g[n]:.4g}" for n in names)] for label, g in rows]
    return text_table(header, body, left=1)


def text_table(header: Sequence[str], body: Sequence[Sequence[str]], left: int = 1) -> str:
    """Aligned plain-text columns: the first ``left`` left-aligned, the others right-aligned."""
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]

    def line(cells):
        return "  ".join(
            c.ljust(w) if i < left else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([line(header), "  ".join("-" * w for w in widths), *map(line, body)])


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)
