"""The report: one static HTML page (``index.html``) and its Markdown twin (``report.md``),
built only from the results store and the run directories.

What a page holds, per task and per setting (variant and reward: one ranking each,
never mixed): the leaderboard with rliable's mean and interquartile mean of the runs'
scores and their stratified-bootstrap 95 % intervals over runs (:mod:`leaderboard.stats`),
with how many runs and distinct evaluation episodes stand behind them,
the ``random`` / ``heuristic`` anchors marked, a normalised score per metric (random = 0,
heuristic = 1) where the setting has both, the reference runs marked as such beside the
user's own (:mod:`leaderboard.overlay` holds them in memory), and the thesis's figures
quoted beneath, never ranked (:mod:`leaderboard.thesis`); the task's runs that are not on
its tables (unfinished, failed, not evaluated, replaced) with the command that puts each
there; learning curves of the finished runs of each entry (a smoothing window,
the mean over seeds with the seeds' range shaded, axes with units; against
agent-steps, or against generations where every run drawn reports ``generation``);
for competitive tasks the batch Bradley–Terry ratings (Elo scale, bootstrap intervals
over games) beside each run's last sequential Elo from training, and the win-rate
matrix of every pair that met; the protocol evaluations of ``harness eval``
(scalability, flexibility, fault tolerance) as plots; and the top policy's episode
as an animated GIF when ``harness render`` made one (``<run_dir>/episode.gif``).
A trained run with no plottable metric is named, with what it did record.

The page is self-contained: the pictures are embedded as base64 data URIs (the PNG
files are also written beside it, for the Markdown). Every string that comes from a
run (names, ids, options) is HTML-escaped when the page is written; the document is
first built as plain blocks (:class:`Doc`), so no text reaches the page unescaped.

Nothing here imports the harness: a task is described by a :class:`TaskInfo`.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from leaderboard import stats
from leaderboard.report import (ANCHORS, RATING_ANCHOR, REFERENCE_PLAYER, Metric, algo_label,
                                default_command, is_reference_player, leaderboard_rows,
                                number, reference_aliases, setting_key, setting_of,
                                source_label, unranked_rows,
                                varying_algo_options, varying_options)
from leaderboard.store import STANDARD_PROTOCOL, Store

UNITS = {
    "length": "episode length (env steps)",
    "return_mean": "return per agent (sum of rewards)",
    "success": "success rate (fraction of episodes)",
    "food_nest_distance": "mean food–nest distance (m)",
    "elo": "Elo rating (sequential, vs snapshots)",
    "fitness_best": "best fitness (sum of rewards, population)",
    "fitness_mean": "mean fitness (sum of rewards, population)",
    "door_open_step": "door-open step (env steps)",
    "food_delivered": "food items delivered",
    "reward_per_agent_step": "reward per agent-step",
}
"""Axis labels of the training metrics a report draws; a metric not named here is not
drawn (a loss says little about a policy), and a run that recorded none is named."""

CURVE_KEYS = ("length", "return_mean", "elo", "fitness_best")
"""Drawn after a task's ranking metrics, when some run recorded them."""

PROTOCOLS_DRAWN = ("scalability", "flexibility", "fault_tolerance")

DPI = 90
"""Pixels an inch of the report's pictures."""


@dataclass(frozen=True)
class TaskInfo:
    """What the report needs to know of a task (``harness.api.Task`` classes give it)."""

    name: str
    ranking: tuple[Metric, ...] = ()
    competitive: bool = False
    description: str = ""
    default_setting: tuple[str, str] | None = None
    """(variant, reward) of the task's defaults: the setting of games between fixed
    players, which need no run (``harness match random heuristic --task T``)."""


# --- the document, as plain blocks --------------------------------------------------

@dataclass
class Doc:
    """A report as a list of blocks; :meth:`html` and :meth:`markdown` write it out,
    escaping every string on the way."""

    title: str
    blocks: list[tuple] = field(default_factory=list)

    def heading(self, level: int, text: str, anchor: str | None = None) -> None:
        self.blocks.append(("h", level, str(text), anchor))

    def para(self, text: str, cls: str = "") -> None:
        self.blocks.append(("p", str(text), cls))

    def table(self, header: list[str], rows: list[list], row_classes: list[str] | None = None,
              cell_styles: list[list[str]] | None = None) -> None:
        self.blocks.append(("table", [str(h) for h in header],
                            [[str(c) for c in r] for r in rows],
                            row_classes or [""] * len(rows), cell_styles))

    def image(self, path: Path, alt: str, mime: str = "image/png") -> None:
        self.blocks.append(("img", Path(path), str(alt), mime))

    def html(self, base: Path) -> str:
        e = html.escape
        out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
               '<meta name="viewport" content="width=device-width, initial-scale=1">',
               f"<title>{e(self.title)}</title>", f"<style>{_CSS}</style></head><body>"]
        out.append(f"<h1>{e(self.title)}</h1>")
        toc = [(b[2], b[3]) for b in self.blocks if b[0] == "h" and b[1] == 2 and b[3]]
        if toc:
            out.append("<nav>" + " · ".join(f'<a href="#{e(a)}">{e(t)}</a>' for t, a in toc)
                       + "</nav>")
        for block in self.blocks:
            kind = block[0]
            if kind == "h":
                _, level, text, anchor = block
                ident = f' id="{e(anchor)}"' if anchor else ""
                out.append(f"<h{level}{ident}>{e(text)}</h{level}>")
            elif kind == "p":
                _, text, cls = block
                out.append(f'<p class="{e(cls)}">{e(text)}</p>' if cls else f"<p>{e(text)}</p>")
            elif kind == "table":
                _, header, rows, classes, styles = block
                out.append("<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in header)
                           + "</tr></thead><tbody>")
                for i, (row, cls) in enumerate(zip(rows, classes)):
                    cells = []
                    for j, c in enumerate(row):
                        style = styles[i][j] if styles else ""
                        cells.append(f'<td style="{e(style)}">{e(c)}</td>' if style
                                     else f"<td>{e(c)}</td>")
                    attr = f' class="{e(cls)}"' if cls else ""
                    out.append(f"<tr{attr}>" + "".join(cells) + "</tr>")
                out.append("</tbody></table>")
            elif kind == "img":
                _, path, alt, mime = block
                data = base64.b64encode(Path(base, path).read_bytes()).decode("ascii")
                out.append(f'<figure><img src="data:{mime};base64,{data}" alt="{e(alt)}">'
                           f"<figcaption>{e(alt)}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"

    def markdown(self) -> str:
        out = [f"# {_md(self.title)}", ""]
        for block in self.blocks:
            kind = block[0]
            if kind == "h":
                out += ["#" * block[1] + " " + _md(block[2]), ""]
            elif kind == "p":
                out += [_md(block[1]), ""]
            elif kind == "table":
                _, header, rows, _, _ = block
                out.append("| " + " | ".join(_md(h) for h in header) + " |")
                out.append("|" + "|".join("---" for _ in header) + "|")
                out += ["| " + " | ".join(_md(c) for c in row) + " |" for row in rows]
                out.append("")
            elif kind == "img":
                out += [f"![{_md(block[2])}]({block[1].as_posix()})", ""]
        return "\n".join(out)


def _md(text: str) -> str:
    """Text for Markdown: HTML-escaped (a Markdown viewer renders raw HTML) and with the
    characters that would break a table cell or start markup escaped."""
    text = html.escape(str(text), quote=False)
    return re.sub(r"([|\\`*_\[\]])", r"\\\1", text).replace("\n", " ")


_CSS = """
body{font-family:system-ui,-apple-system,"DejaVu Sans",sans-serif;margin:2em auto;max-width:72em;
padding:0 1em;color:#222;line-height:1.4}
h1{border-bottom:2px solid #444}h2{margin-top:2em;border-bottom:1px solid #bbb}
nav{margin:.5em 0 1.5em 0}
table{border-collapse:collapse;margin:.5em 0 1em 0;font-size:.92em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left}
th{background:#f0f0f0}tr.anchor td{background:#f7f4e8;font-style:italic}
tr.reference td{background:#eaf1fb}tr.quoted td{background:#f3f3f3;color:#444}
td{font-variant-numeric:tabular-nums}
figure{display:inline-block;vertical-align:top;width:49%;margin:.4em 0;box-sizing:border-box;
padding-right:.5em}img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:.85em;color:#555}p.note{color:#7a4b00}p.small{font-size:.85em;color:#555}
"""


# --- small helpers ------------------------------------------------------------------

def _file_part(text: str) -> str:
    """``text`` as a piece of a file name; past 80 characters, cut with a hash of the whole
    kept, so two long settings that begin alike do not write one picture."""
    part = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text))
    if len(part) <= 80:
        return part
    return part[:71] + "_" + hashlib.sha1(str(text).encode()).hexdigest()[:8]


def _norm(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.2f}"


def _interval(cell: dict | None) -> str:
    if cell is None:
        return "-"
    if cell["low"] == cell["high"] == cell["value"]:  # one run, or runs that all scored alike
        return number(cell["value"])
    return f"{number(cell['value'])} [{number(cell['low'])}, {number(cell['high'])}]"


def _plt():
    import matplotlib
    matplotlib.use("Agg")  # files only: no display is needed or wanted
    import matplotlib.pyplot as plt

    return plt


def _figure(figsize, ncols: int = 1, **kwargs):
    """A figure laid out by matplotlib's constrained layout, which makes room for every
    title, label, tick label, colour bar and outside legend (tight_layout leaves a title
    wider than the figure cut at both ends)."""
    return _plt().subplots(1, ncols, figsize=figsize, layout="constrained", **kwargs)


def _wrapped(text, fig, fontsize: float = 10, inches: float | None = None) -> str:
    """``text`` broken at spaces into lines no wider than ``inches`` (default: the figure's
    width less a margin) at ``fontsize`` points, measured as ``fig`` draws them, so a long
    setting wraps onto a second line rather than run off the picture."""
    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    props = FontProperties(size=fontsize)
    limit = (fig.get_figwidth() - 0.3 if inches is None else inches) * fig.dpi
    lines: list[str] = []
    for word in str(text).split(" "):
        trial = f"{lines[-1]} {word}" if lines else word
        if lines and renderer.get_text_width_height_descent(trial, props, ismath=False)[0] \
                <= limit:
            lines[-1] = trial
        else:
            lines.append(word)
    return "\n".join(lines)


def _fit_y_labels(fig) -> None:
    """A y label taller than its axes (a legend or a wrapped title below or above them
    leaves less room than the figure's height) wrapped again to the axes as drawn, which
    constrained layout cannot do by moving things."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        label = ax.yaxis.label
        room = ax.get_window_extent(renderer).height / fig.dpi
        if label.get_text() and label.get_window_extent(renderer).height / fig.dpi > room:
            label.set_text(_wrapped(label.get_text().replace("\n", " "), fig,
                                    label.get_fontsize(), room))


def _legend(ax, fig, count: int) -> None:
    """The legend inside the axes while its labels are short and few; below them, wrapped,
    where they would cover the curves."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles or count > 12:
        return
    if max(len(label) for label in labels) <= 40 and count <= 6:
        ax.legend(fontsize=8)
        return
    columns = 2 if count > 1 else 1
    fig.legend(handles, [_wrapped(label, fig, 8, fig.get_figwidth() / columns - 1.0)
                         for label in labels],
               loc="outside lower center", ncols=columns, fontsize=8)


def constant_value(series: list[list[float]]) -> float | None:
    """The one value every point of every series holds, or None where they differ (or there
    are none): such a curve is a flat line, said in a sentence instead of drawn."""
    values = {float(v) for points in series for v in points if math.isfinite(v)}
    return values.pop() if len(values) == 1 else None


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` points (fewer at the start)."""
    values = np.asarray(values, dtype=float)
    if window <= 1 or values.size == 0:
        return values
    cum = np.cumsum(np.insert(values, 0, 0.0))
    idx = np.arange(1, values.size + 1)
    lo = np.maximum(0, idx - window)
    return (cum[idx] - cum[lo]) / (idx - lo)


def auto_window(n_points: int) -> int:
    """Smoothing window for a curve of ``n_points`` reports: about 2 % of them."""
    return max(1, int(round(n_points / 50)))


# --- per-setting statistics ---------------------------------------------------------

def scores_of(store: Store, run_ids: list[str], key: str,
              protocol: str = STANDARD_PROTOCOL) -> list[list[float]]:
    """Per run (seed): the episode values of ``key`` in its latest ``protocol`` evaluation."""
    out = []
    for run_id in run_ids:
        ev = store.latest_evaluation(run_id, protocol=protocol)
        if ev is not None:
            out.append([e[key] for e in ev["episodes"] if key in e])
    return out


def _episodes_cell(row: dict) -> str:
    """``30`` or, where runs played the same start layouts, ``30 (10 distinct)``."""
    cells = [c for c in row["intervals"].values() if c]
    if not cells:
        return "0"
    n, distinct = max(c["n_scores"] for c in cells), cells[0].get("distinct_episodes")
    return f"{n}" if distinct is None or distinct >= n else f"{n} ({distinct} distinct)"


def distinct_episodes(store: Store, run_ids: list[str],
                      protocol: str = STANDARD_PROTOCOL) -> int:
    """How many distinct evaluation episodes the runs' latest ``protocol`` evaluations
    hold: distinct reset seeds (an episode without a recorded seed counts as its own).
    Runs that shared ``run.eval_seed`` played the same start layouts: a deterministic
    policy then played the same episodes on every seed."""
    seen: set = set()
    for run_id in run_ids:
        ev = store.latest_evaluation(run_id, protocol=protocol)
        if ev is not None:
            seen.update(s if s is not None else (run_id, i) for i, s in enumerate(ev["seeds"]))
    return len(seen)


def row_intervals(store: Store, run_ids: list[str], ranking, *,
                  reps: int = stats.DEFAULT_REPS) -> dict[str, dict | None]:
    """Per ranking metric, rliable's mean and IQM over the runs ``run_ids`` with their
    intervals (:meth:`stats.Aggregate.as_dict`, None without a score) and how many
    distinct evaluation episodes stand behind them."""
    distinct = distinct_episodes(store, run_ids)
    out = {}
    for metric in ranking:
        agg = stats.aggregate(scores_of(store, run_ids, metric.key), reps=reps,
                              distinct_episodes=distinct)
        out[metric.key] = None if agg is None else agg.as_dict()
    return out


def ranked_settings(store: Store, task: TaskInfo, *, reps: int = stats.DEFAULT_REPS,
                    reference: dict[str, str] | None = None) -> list[dict]:
    """The leaderboard of ``task`` split by setting: ``[{"variant", "reward", "rows"}]``,
    each row of :func:`leaderboard.report.leaderboard_rows` (``reference``: run id ->
    reference name of the reference runs in ``store``) plus ``intervals[key]``
    (:meth:`stats.Aggregate.as_dict`, or None) and ``anchor`` (a fixed policy)."""
    out: dict[tuple[str, str], dict] = {}
    for row in leaderboard_rows(store, task.name, task.ranking, reference=reference):
        setting = out.setdefault(setting_key(row),
                                 {"variant": row["variant"], "reward": row["reward"],
                                  "options": row["options"], "rows": []})
        row["anchor"] = row["algo"] in ANCHORS
        row["intervals"] = row_intervals(store, row["run_ids"], task.ranking, reps=reps)
        setting["rows"].append(row)
    return list(out.values())


def win_rate_matrix(games: list[tuple[str, str, float]]) -> tuple[list[str], np.ndarray,
                                                                  np.ndarray]:
    """(players, score rate of row vs column with draws as half, games between them)."""
    players = list(dict.fromkeys(p for g in games for p in g[:2]))
    index = {p: i for i, p in enumerate(players)}
    n = len(players)
    points, count = np.zeros((n, n)), np.zeros((n, n))
    for a, b, s in games:
        i, j = index[a], index[b]
        points[i, j] += s
        points[j, i] += 1 - s
        count[i, j] += 1
        count[j, i] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(count > 0, points / np.maximum(count, 1), np.nan)
    return players, rate, count


# --- the builder --------------------------------------------------------------------

class _Builder:
    def __init__(self, store: Store, out_dir: Path, reps: int, *,
                 reference: dict[str, str] | None = None, command=default_command,
                 thesis: bool = True):
        self.store = store
        self.out = out_dir
        self.reps = reps
        self.reference = reference or {}
        """Run id -> reference name of the reference runs in ``store``."""
        self.command = command
        self.thesis = thesis
        """Whether reference material (games against reference players, the thesis's
        figures) is shown: False for ``--no-reference``."""
        self.images: list[Path] = []
        self.last_caption = ""
        self.rating_of: dict[str, float] = {}  # batch ratings of the task being written

    def save(self, fig, name: str) -> Path:
        path = Path("img") / name
        (self.out / "img").mkdir(parents=True, exist_ok=True)
        fig.set_dpi(DPI)
        _fit_y_labels(fig)
        fig.savefig(self.out / path, dpi=DPI)
        _plt().close(fig)
        self.images.append(path)
        return path

    # -- leaderboard ---------------------------------------------------------------

    def leaderboard(self, doc: Doc, task: TaskInfo, setting: dict) -> None:
        ranking, rows = task.ranking, setting["rows"]
        normalised = [m for m in ranking
                      if any(r["normalized"].get(m.key) is not None for r in rows)]
        budgets = len({r["steps_budget"] for r in rows if r["steps_budget"] is not None}) > 1
        options = any(r["algo_options"] for r in rows)
        marked = any(r["source"] == "reference" for r in rows)
        header = ["rank", "algo", "backend", "seeds", "episodes"]
        for m in ranking:
            arrow = "↑" if m.higher_is_better else "↓"
            header += [f"{m.label or m.key} {arrow}: mean [95% CI]", "IQM [95% CI]"]
        header += [f"{m.label or m.key}: normalised" for m in normalised]
        header += ["budget (agent-steps)"] * budgets + ["algorithm options"] * options
        header += ["source"] * marked
        body, classes = [], []
        for row in rows:
            cells = [row["rank"], row["algo"] + (" (anchor)" if row["anchor"] else ""),
                     row["backend"], row["n_seeds"], _episodes_cell(row)]
            for m in ranking:
                cell = row["intervals"].get(m.key)
                cells += [_interval(cell and cell["mean"]), _interval(cell and cell["iqm"])]
            cells += [_norm(row["normalized"].get(m.key)) for m in normalised]
            cells += ([f"{row['steps_budget']:,}" if row["steps_budget"] is not None else "-"]
                      * budgets)
            cells += [row["algo_options"] or "defaults"] * options
            cells += [source_label(row)] * marked
            body.append(cells)
            classes.append("anchor" if row["anchor"] else
                           "reference" if row["source"] == "reference" else "")
        doc.table(header, body, classes)
        present = {r["algo"] for r in rows}
        missing = [a for a in ANCHORS if a not in present]
        if missing and not any(r["anchors"] for r in rows):
            variant, reward = setting["variant"], setting["reward"]
            sets = "" if reward == "-" else f" --set task.reward={reward}"
            sets += "".join(f" --set task.{kv.strip()}" for kv in setting["options"].split(",")
                            if kv.strip())
            doc.para(f"No {' or '.join(missing)} anchor in this setting, so no normalised "
                     "score; add one with "
                     + "; ".join(f"`harness run --task {task.name} --algo {a} --variant "
                                 f"{variant}{sets}`" for a in missing) + ".", "note")
        elif any(r["anchors"] for r in rows):
            used = dict.fromkeys(
                f"{a}: " + ("your runs " if u["source"] == "runs" else
                            f"reference {', '.join(u['reference'])}: ")
                + f"{', '.join(u['run_ids'])} ({u['backend']}"
                + (f", reward {u['reward']}: a fixed policy plays the same episodes under "
                   "any reward)" if u.get("reward") else ")")
                for r in rows if r["anchors"] for a, u in r["anchors"].items())
            doc.para("Normalised: (score − random) / (heuristic − random), so random = 0 and "
                     "heuristic = 1 whatever the metric's direction (Atari's human-normalised "
                     "score), against the anchors of the row's backend where there are; "
                     "anchors: " + "; ".join(used) + ".", "small")
        if marked:
            doc.para("Reference rows: the runs kept in the harness's reference/ folder, "
                     "recorded beside yours for this page only (your store is not written).",
                     "small")
        doc.para(f"Each run (seed) is scored by the mean of its evaluation episodes; mean and "
                 f"IQM (the mean of the middle 50 % of the runs' scores) and their 95 % "
                 f"intervals are rliable's: a stratified bootstrap over runs "
                 f"({self.reps:,} resamples). A row of one run has no interval (nothing is "
                 "known of the spread between seeds). Episodes: evaluation episodes in all, "
                 "with the distinct start layouts among them where runs shared some.", "small")

    def quoted(self, doc: Doc, rows: list[dict]) -> None:
        """The thesis's figures of a task: their own table, never ranked."""
        if not rows:
            return
        doc.heading(3, "The thesis's figures (quoted, not ranked)")
        doc.table(["algo", "setting", "figure", "where in the thesis", "claim", "note"],
                  [[r["algo"], _setting_title(r["variant"], r["reward"], r["options"]),
                    r["label"], r["where"], r["claim"] or "-", r["note"] or ""] for r in rows],
                  ["quoted"] * len(rows))
        doc.para("Quoted from the thesis, which ran Unity3D (ML-Agents; Chainer for chapter "
                 "3): its steps are Unity decision steps and its Elo is ML-Agents' training "
                 "Elo against the learner's own snapshots, so these read as targets beside "
                 "the tables, never as rows of a ranking. `harness report --claims "
                 "suites/chapterN.toml` checks your runs against them.", "small")

    def unranked(self, doc: Doc, rows: list[dict]) -> None:
        """The task's runs that no table shows, each with what would put it there."""
        if not rows:
            return
        doc.heading(3, f"Not on the tables ({len(rows)} run{'s' if len(rows) > 1 else ''})")
        doc.table(["run", "algo", "setting", "seed", "status", "why", "command"],
                  [[r["run_id"] + (" (reference)" if r["reference"] else ""),
                    r["algo"] + (f" ({r['algo_options']})" if r["algo_options"] else ""),
                    _setting_title(r["variant"], r["reward"], r["options"]), r["seed"],
                    r["status"], r["why"] + (f": {r['error']}" if r["error"] else ""),
                    r["command"] or "-"] for r in rows])

    # -- learning curves -----------------------------------------------------------

    def curves(self, doc: Doc, task: TaskInfo, variant: str, reward: str, options: str,
               groups: dict[str, list[dict]], anchors: dict[str, dict[str, float]]) -> None:
        """The learning curves of one setting: one line per entry (``groups``: its label ->
        its finished runs, one per seed, as its table row counts them)."""
        groups = {label: [r for r in runs if r["status"] == "finished" and (
            r["steps_done"] > 0 or self.store.metric_keys(r["run_id"]))]
                  for label, runs in groups.items()}
        groups = {label: runs for label, runs in groups.items() if runs}
        trained = [r for runs in groups.values() for r in runs]
        if not trained:
            return
        keys_of = {r["run_id"]: set(self.store.metric_keys(r["run_id"])) for r in trained}
        recorded = set().union(*keys_of.values())
        wanted = [m.key for m in task.ranking] + [k for k in CURVE_KEYS]
        wanted += sorted(k for k in recorded if k in UNITS)  # the rest that have a unit
        wanted = [k for k in dict.fromkeys(wanted) if k in UNITS]
        drawn_any = False
        flat: list[str] = []   # the curves left out: one flat line each
        for key in wanted:
            with_key = {label: [r for r in runs if key in keys_of[r["run_id"]]]
                        for label, runs in groups.items()}
            with_key = {label: runs for label, runs in with_key.items() if runs}
            if not with_key:
                continue
            value = constant_value([[v for _, v in self.store.metric_series(r["run_id"], key)]
                                    for runs in with_key.values() for r in runs])
            if value is not None:
                zero_sum = task.competitive and key == "return_mean" and value == 0
                flat.append(f"{key} {number(value)}" + (
                    " (zero-sum: the teams' rewards cancel; the ratings rank the players)"
                    if zero_sum else ""))
                continue
            path = self.curve(task, variant, reward, options, key, with_key, anchors)
            if path is not None:
                if not drawn_any:
                    doc.heading(4, "Learning curves")
                drawn_any = True
                doc.image(path, f"{task.name} ({_setting_title(variant, reward, options)}): "
                                f"{UNITS[key]}; {self.last_caption}")
        if flat:
            doc.para("Not drawn, the same value at every report of every run (a flat line): "
                     + "; ".join(flat) + ".", "small")
        drawn_eval = False
        for metric in task.ranking:
            path = self.evaluation_curve(task, variant, reward, options, metric.key, groups,
                                         anchors)
            if path is not None:
                if not drawn_eval:
                    doc.heading(4, "Evaluations during training")
                drawn_eval = True
                doc.image(path, f"{task.name} ({_setting_title(variant, reward, options)}): "
                                f"{UNITS.get(metric.key, metric.key)}; {self.last_caption}")
        for r in trained:
            if not keys_of[r["run_id"]] & set(wanted):
                recorded = ", ".join(sorted(keys_of[r["run_id"]])) or "nothing"
                doc.para(f"Run {r['run_id']} ({r['algo']}, seed {r['seed']}) has no plottable "
                         f"training metric: it recorded {recorded}; the report draws "
                         f"{', '.join(wanted)}.", "note")

    def curve(self, task: TaskInfo, variant: str, reward: str, options: str, key: str,
              entries: dict[str, list[dict]],
              anchors: dict[str, dict[str, float]]) -> Path | None:
        # Generations where every run counts them (DNE), else agent-steps for all.
        series = {}
        by_generation = True
        label_of = {r["run_id"]: label for label, runs in entries.items() for r in runs}
        for r in (r for runs in entries.values() for r in runs):
            points = [(s, v) for s, v in self.store.metric_series(r["run_id"], key)
                      if math.isfinite(v)]
            if not points:
                continue
            gens = dict(self.store.metric_series(r["run_id"], "generation"))
            if not gens or any(s not in gens for s, _ in points):
                by_generation = False
            series[r["run_id"]] = (r, points, gens)
        if not series:
            return None
        plt = _plt()
        fig, ax = _figure((8, 4.2))
        groups: dict[str, list] = {}
        for run_id, (r, points, gens) in series.items():
            groups.setdefault(label_of[run_id], []).append((r, points, gens))
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        windows = []
        for g, (entry, members) in enumerate(groups.items()):
            colour = colours[g % len(colours)]
            lines = []
            for r, points, gens in members:
                x = np.array([gens[s] if by_generation else s for s, _ in points], float)
                y = np.array([v for _, v in points], float)
                order = np.argsort(x, kind="stable")
                x, y = x[order], y[order]
                w = auto_window(len(y))
                windows.append(w)
                lines.append((x, smooth(y, w)))
            lo = min(x[0] for x, _ in lines)
            hi = max(x[-1] for x, _ in lines)
            grid = np.linspace(lo, hi, 200) if hi > lo else np.array([lo])
            stack = np.array([np.where((grid >= x[0]) & (grid <= x[-1]),
                                       np.interp(grid, x, y), np.nan) for x, y in lines])
            with np.errstate(all="ignore"), _quiet():
                mean = np.nanmean(stack, axis=0)
            label = f"{entry} ({len(lines)} seed{'s' if len(lines) > 1 else ''})"
            ax.plot(grid, mean, color=colour, label=label, linewidth=1.6)
            if len(lines) > 1:
                with _quiet():
                    ax.fill_between(grid, np.nanmin(stack, axis=0), np.nanmax(stack, axis=0),
                                    color=colour, alpha=0.2, linewidth=0)
        window = max(windows) if windows else 1
        smoothing = (f"a trailing mean over {window} reports" if window > 1
                     else "unsmoothed (few reports)")
        self.last_caption = (f"line: mean over seeds of {smoothing}; band: range over seeds; "
                             "dashed: fixed policies' evaluation")
        return self._finish_curve(
            fig, ax, "curve", task, variant, reward, options, key, anchors, len(groups),
            title=key, xlabel="generation" if by_generation else
            "agent-steps (summed over learners)")

    def _finish_curve(self, fig, ax, prefix: str, task: TaskInfo, variant: str, reward: str,
                      options: str, key: str, anchors: dict[str, dict[str, float]],
                      entries: int, *, title: str, xlabel: str) -> Path:
        """A curve's fixed policies as dashed lines, its title, axes, legend, and its file
        ``PREFIX_TASK_VARIANT_REWARD[_OPTIONS]_KEY.png``."""
        for a, (algo, means) in enumerate(anchors.items()):
            value = means.get(key)
            if value is not None and math.isfinite(value):
                ax.axhline(value, color="0.3", linestyle=("--", ":")[a % 2], linewidth=1,
                           label=f"{algo} (evaluation)")
        where = f"{task.name} · {variant} · reward {reward}"
        where += f" · {options}" if options else ""
        ax.set_title(_wrapped(f"{title}: {where}", fig), fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(_wrapped(UNITS.get(key, key), fig, 10, fig.get_figheight() - 0.8))
        ax.grid(True, alpha=0.3)
        _legend(ax, fig, entries + len(anchors))
        extra = f"_{_file_part(options)}" if options else ""
        return self.save(fig, f"{prefix}_{_file_part(task.name)}_{_file_part(variant)}_"
                              f"{_file_part(reward)}{extra}_{_file_part(key)}.png")

    def evaluation_curve(self, task: TaskInfo, variant: str, reward: str, options: str,
                         key: str, entries: dict[str, list[dict]],
                         anchors: dict[str, dict[str, float]]) -> Path | None:
        """``key``'s evaluations during training (``run.eval_every``): per entry, the mean
        over seeds of each run's evaluation mean at every grid step all its seeds share,
        the seeds' range shaded; None where no run of the setting has any."""
        from leaderboard.store import TRAINING_PROTOCOL

        curves = {}
        for label, runs in entries.items():
            per_run = []
            for r in runs:
                at = {}
                for e in self.store.evaluations(r["run_id"], protocol=TRAINING_PROTOCOL):
                    values = [v[key] for v in e["episodes"]
                              if key in v and math.isfinite(v[key])]
                    if values and "step" in e["setting"]:
                        at[int(e["setting"]["step"])] = float(np.mean(values))
                if at:
                    per_run.append(at)
            steps = sorted(set.intersection(*(set(a) for a in per_run))) if per_run else []
            if steps:
                curves[label] = (steps, np.array([[a[s] for s in steps] for a in per_run]))
        if not curves:
            return None
        plt = _plt()
        fig, ax = _figure((8, 4.2))
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for g, (label, (steps, values)) in enumerate(curves.items()):
            colour = colours[g % len(colours)]
            n = len(values)
            ax.plot(steps, values.mean(axis=0), color=colour, marker="o", markersize=3,
                    linewidth=1.6, label=f"{label} ({n} seed{'s' if n > 1 else ''})")
            if n > 1:
                ax.fill_between(steps, values.min(axis=0), values.max(axis=0), color=colour,
                                alpha=0.2, linewidth=0)
        self.last_caption = ("points: the mean over seeds of each run's evaluation on its "
                             "held-out evaluation seeds (run.eval_every); band: range over "
                             "seeds; dashed: fixed policies' evaluation")
        return self._finish_curve(fig, ax, "evalcurve", task, variant, reward, options, key,
                                  anchors, len(curves),
                                  title=f"{key} in evaluation during training",
                                  xlabel="agent-steps (summed over learners)")

    # -- competitive tasks -----------------------------------------------------------

    def ratings(self, doc: Doc, task: TaskInfo) -> None:
        from leaderboard.ratings import INITIAL_RATING, bradley_terry

        matches = self.store.matches(task.name)
        if not matches:
            doc.para(f"No matches recorded: rate players with `harness match RUN_A RUN_B` "
                     f"(or `harness match random heuristic --task {task.name}`).", "note")
            return
        runs = {r["run_id"]: r for r in self.store.runs(task=task.name)}
        varying = varying_options(list(runs.values()))
        score = {"a": 1.0, "b": 0.0, "draw": 0.5}
        # A match names a reference player ref:NAME: the reference run of that name.
        alias = reference_aliases(self.reference)
        by_setting: dict[tuple[str, str, str], list] = {}
        for m in matches:
            if not self.thesis and any(is_reference_player(m[p], self.reference)
                                       for p in ("player_a", "player_b")):
                continue  # --no-reference: only games between your players and fixed ones
            a, b = (alias.get(m[p], m[p]) for p in ("player_a", "player_b"))
            if a == b:
                continue
            m = {**m, "player_a": a, "player_b": b}
            settings = {setting_of(runs[p], varying) for p in (m["player_a"], m["player_b"])
                        if p in runs}
            if len(settings) > 1:
                key = ("mixed", "mixed", "")
            elif settings:
                key = settings.pop()
            else:
                key = (*(task.default_setting or ("task defaults", "-")), "task defaults")
            by_setting.setdefault(key, []).append((m["player_a"], m["player_b"],
                                                   score[m["winner"]]))
        for key, games in by_setting.items():
            doc.heading(3, "Ratings: " + _setting_title(*key))
            r = bradley_terry(games, anchor=RATING_ANCHOR, anchor_rating=INITIAL_RATING,
                              bootstrap=min(self.reps, 1000), seed=0)
            self.rating_of.update(r.rating)
            normalised = all(a in r.rating for a in ANCHORS) and \
                r.component["random"] == r.component["heuristic"] and \
                r.rating["random"] != r.rating["heuristic"]
            marked = any(is_reference_player(p, self.reference) for p in r.players)
            body, classes = [], []
            for rank, player in enumerate(r.ranked(), 1):
                run = runs.get(player)
                algo = run["algo"] if run else player
                elo = self.store.metric_series(player, "elo") if run else []
                last_elo = number(elo[-1][1]) if elo else "-"
                ci = ("-" if not math.isfinite(r.ci_low[player])
                      else "held (anchor)" if player == RATING_ANCHOR
                      else f"{r.ci_low[player]:.0f} to {r.ci_high[player]:.0f}")
                cells = [rank, player, algo, f"{r.rating[player]:.0f}", ci, last_elo,
                         r.games[player], f"{r.wins[player]}-{r.draws[player]}-"
                                          f"{r.losses[player]}"]
                reference = is_reference_player(player, self.reference)
                if normalised:
                    cells.append(_norm((r.rating[player] - r.rating["random"])
                                       / (r.rating["heuristic"] - r.rating["random"])
                                       if r.component[player] == r.component["random"]
                                       else None))
                if marked:
                    cells.append("reference " + self.reference.get(
                        player, player[len(REFERENCE_PLAYER):]) if reference
                        else "fixed" if player in ANCHORS else "yours")
                body.append(cells)
                classes.append("anchor" if player in ANCHORS or algo in ANCHORS
                               else "reference" if reference else "")
            doc.table(["rank", "player", "algo", "batch rating (BT, Elo scale)", "95% CI",
                       "sequential Elo (training, last)", "games", "W-D-L",
                       *["normalised (random 0, heuristic 1)"] * normalised,
                       *["source"] * marked], body, classes)
            doc.para(f"Bradley–Terry maximum a posteriori ratings from {len(games)} games "
                     f"({r.anchor}), bootstrap percentile intervals over the games. The "
                     "sequential Elo is the learner's rating against its own snapshots "
                     "during training: a different pool, shown for comparison only.", "small")
            if len(set(r.component.values())) > 1:
                doc.para("Some players never met, even through others: their ratings "
                         "do not compare across groups.", "note")
            players, rate, count = win_rate_matrix(games)
            styles, rows = [], []
            for i, p in enumerate(players):
                cells, style = [p], [""]
                for j in range(len(players)):
                    if count[i, j] == 0:
                        cells.append("-" if i != j else "")
                        style.append("")
                    else:
                        v = rate[i, j]
                        cells.append(f"{v:.0%} ({int(count[i, j])})")
                        style.append(f"background:rgb({int(255 - 120 * v)},{int(135 + 120 * v)},"
                                     f"{int(160)})")
                rows.append(cells)
                styles.append(style)
            doc.heading(4, "Win-rate matrix")
            doc.para("Score rate of the row player against the column player (draws count "
                     "half), games in brackets.", "small")
            doc.table(["row vs column", *players], rows, cell_styles=styles)

    # -- protocol evaluations ------------------------------------------------------------

    def protocols(self, doc: Doc, task: TaskInfo, runs: list[dict]) -> None:
        if not task.ranking:
            metrics = [("success", "success rate (fraction of episodes)")]
        else:
            metrics = [(m.key, UNITS.get(m.key, m.label or m.key)) for m in task.ranking]
        for protocol in PROTOCOLS_DRAWN:
            # run -> factor -> [(value, scores)]
            found: dict[str, dict[str, list]] = {}
            evs = [(r, ev) for r in runs
                   for ev in self.store.evaluations(r["run_id"], protocol=protocol)]
            # An option a protocol sets to one value everywhere (fault_tolerance's fail_at)
            # is not what the plot is against.
            seen: dict[str, set] = {}
            for _, ev in evs:
                for k, v in ev["setting"].items():
                    seen.setdefault(k, set()).add(json.dumps(v, sort_keys=True, default=str))
            for r, ev in evs:
                keys = sorted(k for k in ev["setting"] if len(seen[k]) > 1) or sorted(ev["setting"])
                factor = ", ".join(keys) or "setting"
                value = ", ".join(str(ev["setting"][k]) for k in keys)
                found.setdefault(r["run_id"], {}).setdefault(factor, []).append(
                    (value, ev["episodes"]))
            if not found:
                continue
            doc.heading(3, f"{protocol.replace('_', ' ')} (harness eval --protocol {protocol})")
            factors = list(dict.fromkeys(f for per in found.values() for f in per))
            for factor in factors:
                for key, unit in metrics:
                    path = self.protocol_plot(task, protocol, factor, key, unit,
                                              {rid: per[factor] for rid, per in found.items()
                                               if factor in per}, runs)
                    if path is not None:
                        doc.image(path, f"{task.name}, {protocol}: {unit} against {factor} "
                                        "(mean, 95% bootstrap interval over the trials)")

    def protocol_plot(self, task: TaskInfo, protocol: str, factor: str, key: str, unit: str,
                      per_run: dict[str, list], runs: list[dict]) -> Path | None:
        by_id = {r["run_id"]: r for r in runs}
        values = list(dict.fromkeys(v for evs in per_run.values() for v, _ in evs))
        numeric = all(_is_number(v) for v in values)
        if numeric:
            values.sort(key=float)
        labels = {run_id: f"{by_id[run_id]['algo']} seed {by_id[run_id]['seed']} "
                          f"({by_id[run_id]['variant']})" for run_id in per_run}
        twice = {label for label in labels.values() if list(labels.values()).count(label) > 1}
        labels = {run_id: label + (f": {run_id}" if label in twice else "")
                  for run_id, label in labels.items()}   # runs of two settings alike
        plt = _plt()
        fig, ax = _figure((7, 3.8))
        drawn = False
        for n, (run_id, evs) in enumerate(per_run.items()):
            latest = {v: eps for v, eps in evs}  # the newest evaluation of each value
            xs, ys, lo, hi = [], [], [], []
            for i, v in enumerate(values):
                scores = [e[key] for e in latest.get(v, []) if key in e]
                mean = stats.episode_interval(scores, reps=min(self.reps, 1000))
                if mean is None:
                    continue
                xs.append(float(v) if numeric else i)
                ys.append(mean.value)
                lo.append(mean.value - mean.low)
                hi.append(mean.high - mean.value)
            if not xs:
                continue
            offset = 0 if numeric else (n - (len(per_run) - 1) / 2) * 0.08
            ax.errorbar(np.array(xs) + offset, ys, yerr=[lo, hi], marker="o", capsize=3,
                        label=labels[run_id])
            drawn = True
        if not drawn:
            plt.close(fig)
            return None
        if not numeric:
            ax.set_xticks(range(len(values)))
            long = max(len(str(v)) for v in values) * len(values) > 60
            ax.set_xticklabels([_wrapped(v, fig, 8, 2.0) for v in values],
                               rotation=20 if long else 0, ha="right" if long else "center",
                               fontsize=8 if long else None)
        ax.set_xlabel(_wrapped(factor, fig))
        ax.set_ylabel(_wrapped(unit, fig, 10, fig.get_figheight() - 0.8))
        ax.set_title(_wrapped(f"{task.name}: {protocol.replace('_', ' ')}", fig), fontsize=10)
        ax.grid(True, alpha=0.3)
        _legend(ax, fig, len(per_run))
        return self.save(fig, f"protocol_{_file_part(task.name)}_{protocol}_"
                              f"{_file_part(factor)}_{_file_part(key)}.png")

    # -- a rendered episode --------------------------------------------------------------

    def episode_gif(self, doc: Doc, task: TaskInfo, settings: list[dict]) -> None:
        """The GIF of the top policy that has one: the best-ranked row of each setting in
        turn, or for a competitive task the best-rated player."""
        if task.competitive:
            candidates = [(s, r) for s in settings for r in s["rows"]]
            def rated(row: dict) -> float:  # a fixed policy plays under its own name
                names = [*row["run_ids"], *([row["algo"]] if row["anchor"] else [])]
                return max((self.rating_of.get(n, -math.inf) for n in names), default=-math.inf)

            candidates.sort(key=lambda c: -rated(c[1]))
        else:
            candidates = [(s, s["rows"][0]) for s in settings if s["rows"]]
        for setting, row in candidates:
            for run_id in row["run_ids"]:
                run = self.store.get_run(run_id)
                gif = Path(run["run_dir"] or "") / "episode.gif"
                if run["run_dir"] and gif.is_file():
                    target = Path("img") / f"episode_{_file_part(run_id)}.gif"
                    (self.out / "img").mkdir(parents=True, exist_ok=True)
                    (self.out / target).write_bytes(gif.read_bytes())
                    doc.heading(4, "An episode of the top policy")
                    doc.image(target, f"{run_id} ({row['algo']}, "
                                      f"{_setting_title(*setting_key_of(setting))}): "
                                      "rendered episodes, top view", mime="image/gif")
                    self.episode_pictures(doc, task, run_id, gif)
                    return

    def episode_pictures(self, doc: Doc, task: TaskInfo, run_id: str, gif: Path) -> None:
        """Trajectories over the top view and, for volleyball, passer and catcher heat maps,
        from the ``episode.json`` that ``harness render`` wrote beside the GIF."""
        recorded = gif.with_suffix(".json")
        if not recorded.is_file():
            return
        try:
            data = json.loads(recorded.read_text())
            import imageio.v3 as iio

            background = iio.imread(gif, index=0)[..., :3]
            if data.get("view"):   # the top view inside the frame's header and legend bands
                top, left, height, width = data["view"]
                background = background[top:top + height, left:left + width]
        except (OSError, ValueError, ImportError) as exc:
            doc.para(f"Could not read the rendered episode: {type(exc).__name__}: {exc}", "note")
            return
        x0, y0, x1, y1 = data["bounds"]
        tracks = data.get("tracks") or []
        if tracks and tracks[0]:
            path = np.asarray(tracks[0], float)          # (steps, robots, 2)
            fig, ax = _figure((7, 7 * (y1 - y0) / max(x1 - x0, 1e-9) + 0.6))
            ax.imshow(background, extent=(x0, x1, y0, y1), alpha=0.55)
            for r in range(path.shape[1]):
                line, = ax.plot(path[:, r, 0], path[:, r, 1], linewidth=1)
                ax.plot(*path[0, r], "o", color=line.get_color(), markersize=3)
                ax.plot(*path[-1, r], "x", color=line.get_color(), markersize=5)
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            ax.set_title(_wrapped(f"{task.name}: robot trajectories of one episode "
                                  f"({len(path) - 1} steps; o start, x end)", fig), fontsize=10)
            doc.image(self.save(fig, f"episode_{_file_part(run_id)}_tracks.png"),
                      f"{run_id}: each robot's path over the top view (the first frame)")
        every_touch = [e for episode in data.get("events") or [] for e in episode
                       if e.get("kind") == "hit"]
        touches = [e for e in every_touch if e.get("role") in ("passer", "catcher")]
        if every_touch and not touches:
            doc.para(f"No passes in the rendered episodes ({len(every_touch)} touches, none a "
                     "pass): no passer or catcher heat map.", "note")
        if touches:
            fig, axes = _figure((10, 3.6), 2, sharey=True)
            for ax, role in zip(axes, ("passer", "catcher")):
                xy = np.array([[e["x"], e["y"]] for e in touches if e["role"] == role], float)
                ax.imshow(background, extent=(x0, x1, y0, y1), alpha=0.35)
                if len(xy):
                    h = ax.hist2d(xy[:, 0], xy[:, 1], bins=(20, 10), range=((x0, x1), (y0, y1)),
                                  cmap="magma_r", cmin=1, alpha=0.85)
                    fig.colorbar(h[3], ax=ax, label="touches")
                ax.set_title(f"{role}: {len(xy)} touches", fontsize=10)
                ax.set_xlabel("x (m)")
            axes[0].set_ylabel("y (m)")
            episodes = len(data.get("events") or [])
            doc.image(self.save(fig, f"episode_{_file_part(run_id)}_heat.png"),
                      f"{run_id}: where the passer and the catcher touched the ball, "
                      f"{episodes} rendered episode(s)")

    def distance_boxes(self, doc: Doc, task: TaskInfo, runs: list[dict]) -> None:
        """Box plots of a per-episode distance (volleyball's ``lost_point_distance``, thesis
        Fig. 4.17) over each run's latest standard evaluation."""
        for key, label in (("lost_point_distance", "mean ball–agent distance at a lost "
                                                    "point (m)"),
                           ("receive_teammate_distance", "teammate distance when receiving "
                                                         "(m)")):
            boxes = []
            for r in runs:
                ev = self.store.latest_evaluation(r["run_id"])
                if ev is None:
                    continue
                values = [e[key] for e in ev["episodes"] if math.isfinite(e.get(key, math.nan))]
                if values:
                    mark = " (ref.)" if r["run_id"] in self.reference else ""
                    boxes.append((f"{r['algo']} s{r['seed']}{mark}", values))
            if not boxes:
                continue
            fig, ax = _figure((max(4.5, 1.2 * len(boxes) + 2), 3.6))
            ax.boxplot([v for _, v in boxes])
            ax.set_xticks(range(1, len(boxes) + 1))
            ax.set_xticklabels([n for n, _ in boxes], rotation=20, fontsize=8)
            ax.set_ylabel(_wrapped(label, fig, 10, fig.get_figheight() - 0.8))
            ax.grid(True, alpha=0.3)
            ax.set_title(_wrapped(f"{task.name}: {key} over evaluation episodes", fig),
                         fontsize=10)
            doc.image(self.save(fig, f"box_{_file_part(task.name)}_{key}.png"),
                      f"{task.name}: {label}, one box per run (latest standard evaluation)")


class _quiet:
    """Silence numpy's 'mean of empty slice' where a grid point has no seed."""

    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)


def setting_key_of(setting: dict) -> tuple[str, str, str]:
    return setting["variant"], setting["reward"], setting.get("options", "")


def _setting_title(variant: str, reward: str, options: str = "") -> str:
    return f"variant {variant}, reward {reward}" + (f", {options}" if options else "")


def _is_number(v) -> bool:
    try:
        float(v)
        return True
    except (TypeError, ValueError):
        return False


def _anchor_means(store: Store, rows: list[dict]) -> dict[str, dict[str, float]]:
    out = {}
    for row in rows:
        if row["anchor"]:
            ev = store.latest_evaluation(row["run_ids"][0])
            if ev is not None:
                out[row["algo"]] = {k: v for k, v in ev["summary"]["mean"].items()
                                    if v is not None}
    return out


def task_blocks(builder: _Builder, doc: Doc, task: TaskInfo) -> dict:
    """Append one task's part of the report to ``doc``; returns its data (for JSON)."""
    store = builder.store
    builder.rating_of = {}
    doc.heading(2, task.name, anchor=f"task-{_file_part(task.name)}")
    if task.description:
        doc.para(task.description, "small")
    if task.ranking:
        order = ", ".join(f"{m.label or m.key} ({'higher' if m.higher_is_better else 'lower'}"
                          " is better)" for m in task.ranking)
        doc.para(f"Ranked by {order}; ties go to the next metric. One ranking per setting "
                 "(variant, reward, and any task option that differs between the runs); "
                 "finished runs, latest standard evaluation.")
    settings = ranked_settings(store, task, reps=builder.reps, reference=builder.reference)
    runs = store.runs(task=task.name)
    by_id = {r["run_id"]: r for r in runs}
    if task.competitive:
        builder.ratings(doc, task)
    varying, varying_algo = varying_options(runs), varying_algo_options(runs)
    budgets = len({r["steps_budget"] for s in settings for r in s["rows"]
                   if r["steps_budget"] is not None}) > 1
    seen = set()
    for setting in settings:
        key = (setting["variant"], setting["reward"], setting["options"])
        seen.add(key)
        doc.heading(3, _setting_title(*key).capitalize())
        if task.ranking:
            builder.leaderboard(doc, task, setting)
        else:
            doc.para("Competitive: ranked by the ratings above; the runs of this setting:")
            doc.table(["algo", "backend", "seeds", "runs"],
                      [[r["algo"] + (f" ({r['algo_options']})" if r["algo_options"] else ""),
                        r["backend"], r["n_seeds"], ", ".join(r["run_ids"])
                        + (" (reference)" if r["source"] == "reference" else "")]
                       for r in setting["rows"]])
        # The runs of each row, as its table counts them: one finished run per seed.
        builder.curves(doc, task, *key,
                       {_entry_label(r, budgets): [by_id[i] for i in r["run_ids"]]
                        for r in setting["rows"]},
                       _anchor_means(store, setting["rows"]))
    finished: dict[tuple[str, str, str], dict[str, list[dict]]] = {}
    for r in runs:  # finished runs not yet evaluated: their curves only
        key = setting_of(r, varying)
        if r["status"] == "finished" and key not in seen:
            label = "/".join([r["algo"], r["backend"]]) + (
                f" {algo_label(r, varying_algo)}" if algo_label(r, varying_algo) else "")
            finished.setdefault(key, {}).setdefault(label, []).append(r)
    for key, groups in finished.items():
        doc.heading(3, _setting_title(*key).capitalize())
        doc.para("No finished, evaluated run in this setting yet.", "note")
        builder.curves(doc, task, *key, groups, {})
    if not runs and not task.competitive:
        doc.para("No run of this task is recorded.", "note")
    quoted = []
    if builder.thesis:
        from leaderboard.thesis import quoted_rows

        quoted = quoted_rows(task.name)
        builder.quoted(doc, quoted)
    rated = set(builder.rating_of)
    shown = rated or {i for s in settings for r in s["rows"] for i in r["run_ids"]}
    unranked = unranked_rows(store, task.name, shown, reference=builder.reference,
                             rated=bool(rated), command=builder.command)
    builder.unranked(doc, unranked)
    builder.protocols(doc, task, runs)
    builder.distance_boxes(doc, task, [r for r in runs if r["status"] == "finished"])
    builder.episode_gif(doc, task, settings)
    return {"task": task.name, "settings": settings, "quoted": quoted, "unranked": unranked}


def _entry_label(row: dict, budgets: bool) -> str:
    """How a curve names a table row: algo/backend, its algorithm options, its budget
    where budgets differ, and whether it is a reference row."""
    label = f"{row['algo']}/{row['backend']}"
    label += f" {row['algo_options']}" if row["algo_options"] else ""
    label += f" {row['steps_budget']:,} steps" if budgets and row["steps_budget"] else ""
    return label + (" (reference)" if row["source"] == "reference" else "")


def claims_blocks(doc: Doc, claims: list[dict]) -> None:
    """The "Thesis claims" section: per suite (chapter) one line per claim, the thesis's
    number next to the measured one with its verdict, n and budget, then the selected
    runs' numbers. ``claims``: one dict a suite, as the experiments wing makes them
    (``harness.experiments.claims.section``): ``suite``, ``description``, ``claims`` (one
    result a claim, each with its ``verdict``), ``counts`` (verdict -> how many),
    ``summary`` and ``runs`` (each ``{"header", "rows"}``, the summary's rows one a claim)."""
    doc.heading(2, "Thesis claims", anchor="claims")
    doc.para("Each claim selects finished runs by task, algorithm, variant and stored "
             "options, at the largest budget the store holds for it, and checks the "
             "direction of the thesis's number: reproduced, not reproduced, inconclusive "
             "(games that cannot tell: the 95 % intervals hold the bound or overlap) or not "
             "measured (no finished, evaluated run or no game).", "small")
    colour = {"reproduced": "background:#e3f4e1", "not reproduced": "background:#f8e0e0",
              "inconclusive": "background:#fdf3d0", "not measured": "background:#eeeeee"}
    for sec in claims:
        doc.heading(3, f"Suite {sec['suite']}")
        if sec["description"]:
            doc.para(sec["description"], "small")
        doc.para(", ".join(f"{n} {v}" for v, n in sec["counts"].items()))
        header, rows = sec["summary"]["header"], sec["summary"]["rows"]
        styles = [[""] * (len(header) - 1) + [colour.get(r["verdict"], "")]
                  for r in sec["claims"]]
        doc.table(header, rows, cell_styles=styles)
        doc.para("The selected runs, with the thesis's numbers of the claims that use them:",
                 "small")
        doc.table(sec["runs"]["header"], sec["runs"]["rows"])


def build_report(store: Store, tasks: list[TaskInfo], out_dir: str | os.PathLike, *,
                 reps: int = stats.DEFAULT_REPS, title: str = "harness report",
                 progress=None, claims: list | None = None,
                 reference: dict[str, str] | None = None, command=default_command,
                 thesis: bool = True, source: str | None = None) -> dict[str, Path]:
    """Write ``index.html`` (self-contained), ``report.md`` (pictures in ``img/``) and
    ``report.json`` (the numbers) into ``out_dir``; returns their paths.
    ``progress(done, total, what)`` is called after each task when given. ``reference``
    (run id -> name) marks the reference runs ``store`` holds (a
    :class:`leaderboard.overlay.StoreCopy` of the user's with them added); ``command(action,
    run)`` says what puts a run not on the tables there
    (:func:`leaderboard.report.default_command`); ``thesis`` False leaves out the thesis's
    figures and the games against reference players; ``source`` is the store named as
    the page's source (default: ``store.path``). ``claims``
    (see :func:`claims_blocks`) adds the "Thesis claims" section before the tasks, and
    to ``report.json``, after the tasks' entries, one entry ``{"thesis_claims": [{"suite",
    "description", "claims"}]}``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # Pictures of an earlier report in this folder would linger in the Markdown's folder.
    for old in (out / "img").glob("*"):
        if old.is_file() and old.name.startswith(("curve_", "protocol_", "episode_", "box_")):
            old.unlink()
    builder = _Builder(store, out, reps, reference=reference, command=command, thesis=thesis)
    doc = Doc(title)
    doc.para(f"Built from {source or store.path}"
             + (f" and {len(set(reference.values()))} reference run(s)" if reference else "")
             + ". Every number comes from the store's recorded runs, evaluations and matches "
             "(the thesis's figures excepted: quoted, never ranked); `harness report` "
             "rebuilds this page.", "small")
    data: list = []
    if claims:
        claims_blocks(doc, claims)
    for i, task in enumerate(tasks):
        data.append(task_blocks(builder, doc, task))
        if progress is not None:
            progress(i + 1, len(tasks), task.name)
    if not tasks:
        doc.para("No task has recorded runs or matches yet.", "note")
    if claims:
        data.append({"thesis_claims": [{k: sec[k] for k in ("suite", "description", "claims")}
                                       for sec in claims]})
    paths = {"html": out / "index.html", "markdown": out / "report.md",
             "json": out / "report.json"}
    paths["html"].write_text(doc.html(out), encoding="utf-8")
    paths["markdown"].write_text(doc.markdown(), encoding="utf-8")
    paths["json"].write_text(json.dumps(data, indent=2, default=_json_default) + "\n",
                             encoding="utf-8")
    return paths


def _json_default(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(f"not JSON: {type(value).__name__}")
