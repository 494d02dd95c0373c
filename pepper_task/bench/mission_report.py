"""Aggregation, confidence intervals, markdown and plots of ``pepper-task bench mission``.

Everything here is a pure function of the per-trial records (``trials.jsonl`` lines, see
:func:`pepper_task.bench.mission.trial_record`), so it is tested without a simulator.

Success rates carry 95 % Wilson score intervals (Wilson 1927; Brown, Cai and DasGupta 2001
recommend it over the normal approximation for small n and rates near 0 or 1):

.. math:: \\frac{\\hat p + z^2/2n}{1 + z^2/n} \\pm \\frac{z}{1 + z^2/n}
          \\sqrt{\\frac{\\hat p (1 - \\hat p)}{n} + \\frac{z^2}{4 n^2}},\\qquad z = 1.96

The thesis's own figures (table 8.1, chapter 7 counts) are kept in :data:`THESIS_TABLE_8_1`
and :data:`THESIS_TABLE_7_1` and printed side by side with ours.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pepper_task.bench.jobs import finite, median
from trees.stages import METHODS  # the benchmark's report order (one definition)

#: Two-sided 95 % standard normal quantile.
Z_95 = 1.959963984540054


@dataclass(frozen=True)
class ThesisColumn:
    """One column of thesis table 8.1 (section 8.1) with the counts behind it (chapter 7)."""

    label: str  # the thesis's name of the method
    time_s: float  # "Time Performance (sec)"
    success_rate: float  # "Success Rate"
    sensitivity: float  # "Sensitivity Rate"
    successes: int  # counts the rate comes from (chapter 7)
    trials: int
    note: str


#: Thesis table 8.1. MoveIt: 33 of 144 box positions solved (section 7.1, fig. 7.4), time =
#: planning time. 5-DOF PBVS: 3 of 15 grasps (section 7.1), 33 s to reach. 6-DOF PBVS: 72 %
#: in table 8.1 = 18 of 25 ("Actual Yes" of fig. 7.11; the text says 17 of 25 = 68 %), 28 s
#: for the arm servo, the base servo not counted (it "takes an extra 30 seconds").
THESIS_TABLE_8_1: dict[str, ThesisColumn] = {
    "openloop": ThesisColumn(
        "MoveIt!", 2.6, 0.232, 1.0, 33, 144, "IK/planning time only; simulated arm"
    ),
    "pbvs5": ThesisColumn("5-DOF PBVS", 33.0, 0.20, 0.4, 3, 15, "arm servo time"),
    "pbvs6": ThesisColumn(
        "6-DOF PBVS", 28.0, 0.72, 0.8, 18, 25, "arm servo time; base servo +30 s"
    ),
}

#: Our method names as the tables print them.
METHOD_LABELS: dict[str, str] = {
    "pbvs6": "6-DOF PBVS (arm + base yaw)",
    "pbvs5": "5-DOF PBVS (arm)",
    "openloop": "open-loop IK (MoveIt stand-in)",
}

#: Thesis table 7.1: lambda_inf -> (||e_t|| [mm], ||e_theta|| [deg], convergence time [s]).
THESIS_TABLE_7_1: dict[str, tuple[float, float, float]] = {
    "linf=0.02": (1.0, 1.0, 30.0),
    "linf=0.07": (4.0, 3.0, 25.0),
    "linf=0.1": (6.0, 8.0, 12.0),
}


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (module docstring); (0, 1) for n = 0."""
    if trials < 0 or not 0 <= successes <= max(trials, 0):
        raise ValueError(f"need 0 <= successes <= trials, got {successes}/{trials}")
    if trials == 0:
        return 0.0, 1.0
    n = float(trials)
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends (rounding)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


def stage_time(trial: Mapping[str, Any], stage: str) -> float | None:
    """Simulated duration [s] of ``stage`` in the trial's ``stages`` list (None if absent)."""
    for s in trial.get("stages") or ():
        if s.get("name") == stage:
            v = s.get("sim_time_s")
            return float(v) if finite([v]) else None
    return None


def lift_verdicts(trials: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Confusion matrix of the robot's own verdict against the truth, as thesis figs. 7.6
    and 7.11: "predicted yes" = stage 5 (close, lift, verify by vision) succeeded, "actual
    yes" = the box was lifted (grasp success). Sensitivity = TP / (TP + FN).
    """
    tp = fp = fn = tn = 0
    for t in trials:
        predicted = any(
            s.get("name") == "close_and_lift" and s.get("status") == "SUCCESS"
            for s in t.get("stages") or ()
        )
        actual = bool(t.get("grasp_success"))
        tp += predicted and actual
        fp += predicted and not actual
        fn += actual and not predicted
        tn += not predicted and not actual
    return {
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "tn": tn,
        "sensitivity": tp / (tp + fn) if tp + fn else None,
    }


def summarise_method(trials: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate the trials of one method.

    Rates count every trial (a crashed trial is a failure). Times are medians over the trials
    that reached the event (grasp, delivery); final hand errors over the trials whose hand
    servo produced one. ``median_hand_servo_time_s`` (stage 4, the time thesis table 8.1
    reports) and ``median_base_servo_time_s`` (stage 2) are over the grasped trials.
    ``realtime_factor`` = total simulated time / total wall time; ``cpu_realtime_factor``
    the same per CPU second of the trials' processes (what an idle core would give when
    other work shares the machine).
    """
    grasped = [t for t in trials if t.get("grasp_success")]
    n = len(trials)
    grasps = sum(bool(t.get("grasp_success")) for t in trials)
    deliveries = sum(bool(t.get("delivery_success")) for t in trials)
    g_lo, g_hi = wilson_interval(grasps, n)
    d_lo, d_hi = wilson_interval(deliveries, n)
    sim = sum(finite(t.get("sim_time_s") for t in trials))
    wall = sum(finite(t.get("wall_time_s") for t in trials))
    cpu = sum(finite(t.get("cpu_time_s") for t in trials))
    stages = Counter(
        str(t.get("failure_stage") or "unknown") for t in trials if not t.get("delivery_success")
    )
    grasp_stages = Counter(
        str(t.get("failure_stage") or "unknown") for t in trials if not t.get("grasp_success")
    )
    return {
        "trials": n,
        "grasp_successes": grasps,
        "grasp_success_rate": grasps / n if n else 0.0,
        "grasp_success_ci95_low": g_lo,
        "grasp_success_ci95_high": g_hi,
        "delivery_successes": deliveries,
        "delivery_success_rate": deliveries / n if n else 0.0,
        "delivery_success_ci95_low": d_lo,
        "delivery_success_ci95_high": d_hi,
        "median_time_to_grasp_s": median(
            t.get("time_to_grasp_s") for t in trials if t.get("grasp_success")
        ),
        "median_time_to_deliver_s": median(
            t.get("time_to_deliver_s") for t in trials if t.get("delivery_success")
        ),
        "median_hand_servo_time_s": median(stage_time(t, "hand_servo") for t in grasped),
        "median_base_servo_time_s": median(stage_time(t, "base_servo") for t in grasped),
        "median_final_t_mm": median(t.get("final_t_mm") for t in trials),
        "median_final_r_deg": median(t.get("final_r_deg") for t in trials),
        "lift_verdicts": lift_verdicts(trials),
        "mean_retries": float(np.mean(finite(t.get("retries") for t in trials) or [0.0])),
        "crashed": sum(bool(t.get("crashed")) for t in trials),
        "failure_stages": dict(sorted(stages.items())),
        "grasp_failure_stages": dict(sorted(grasp_stages.items())),
        "sim_time_s_total": sim,
        "wall_time_s_total": wall,
        "realtime_factor": sim / wall if wall > 0 else None,
        "cpu_time_s_total": cpu,
        "cpu_realtime_factor": sim / cpu if cpu > 0 else None,
    }


def summarise(
    trials: Sequence[Mapping[str, Any]], methods: Sequence[str] = METHODS
) -> dict[str, dict[str, Any]]:
    """method -> :func:`summarise_method` of its trials (methods without trials left out)."""
    out = {}
    for m in methods:
        mine = [t for t in trials if t.get("method") == m]
        if mine:
            out[m] = summarise_method(mine)
    return out


def _pct(rate: float | None) -> str:
    return "-" if rate is None else f"{100.0 * rate:.1f}%"


def _num(v: float | None, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


def _rate_cell(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{_pct(k / n if n else None)} ({k}/{n}) [{100 * lo:.0f}-{100 * hi:.0f}%]"


def markdown_table(summary: Mapping[str, Mapping[str, Any]]) -> str:
    """Our results per method side by side with thesis table 8.1 (one pair of columns each)."""
    methods = [m for m in METHODS if m in summary] + [m for m in summary if m not in METHODS]
    header = ["metric"]
    for m in methods:
        thesis = THESIS_TABLE_8_1.get(m)
        if thesis is not None:
            header.append(f"thesis: {thesis.label}")
        header.append(f"ours: {METHOD_LABELS.get(m, m)}")
    rows: list[list[str]] = []

    def row(name: str, ours: Any, theirs: Any) -> None:
        cells = [name]
        for m in methods:
            if m in THESIS_TABLE_8_1:
                cells.append(theirs(THESIS_TABLE_8_1[m]))
            cells.append(ours(summary[m]))
        rows.append(cells)

    row(
        "grasp success [95% CI]",
        lambda s: _rate_cell(s["grasp_successes"], s["trials"]),
        lambda t: _rate_cell(t.successes, t.trials) + f" (table: {_pct(t.success_rate)})",
    )
    row(
        "delivery success [95% CI]",
        lambda s: _rate_cell(s["delivery_successes"], s["trials"]),
        lambda t: "not measured",
    )
    row(
        "time (s): table 8.1 / ours: median hand servo (stage 4) of the grasps",
        lambda s: _num(s.get("median_hand_servo_time_s")),
        lambda t: f"{t.time_s:g} ({t.note})",
    )
    row(
        "median base servo (stage 2) of the grasps (s)",
        lambda s: _num(s.get("median_base_servo_time_s")),
        lambda t: "30 (section 8.1)" if t.label.startswith("6") else "-",
    )
    row(
        "median time to grasp, from the start (s)",
        lambda s: _num(s["median_time_to_grasp_s"]),
        lambda t: "about 60 (section 8.1)" if t.label.startswith("6") else "-",
    )
    row(
        "median time to deliver (s)",
        lambda s: _num(s["median_time_to_deliver_s"]),
        lambda t: "-",
    )
    row(
        "median final hand error (mm / deg)",
        lambda s: f"{_num(s['median_final_t_mm'])} / {_num(s['median_final_r_deg'], '.2f')}",
        lambda t: "1 / 5 (6-DOF, fig. 7.12)" if t.label.startswith("6") else "-",
    )
    row(
        "sensitivity: vision lift check against the truth, TP/(TP+FN)",
        lambda s: (
            _num(s["lift_verdicts"]["sensitivity"], ".2f")
            + " (TP {tp}, FP {fp}, FN {fn}, TN {tn})".format(**s["lift_verdicts"])
        ),
        lambda t: f"{t.sensitivity:g}",
    )
    row("mean retries", lambda s: _num(s["mean_retries"], ".2f"), lambda t: "-")
    row(
        "real-time factor: sim s per wall s (per CPU s)",
        lambda s: (
            f"{_num(s['realtime_factor'], '.2f')} ({_num(s.get('cpu_realtime_factor'), '.2f')})"
        ),
        lambda t: "-",
    )
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def failure_table(summary: Mapping[str, Mapping[str, Any]]) -> str:
    """Where the trials that did not deliver stopped, per method."""
    stages = sorted({s for m in summary.values() for s in m["failure_stages"]})
    if not stages:
        return "All trials delivered."
    lines = [
        "| method | " + " | ".join(stages) + " |",
        "|---|" + "|".join("---" for _ in stages) + "|",
    ]
    for m, s in summary.items():
        cells = [str(s["failure_stages"].get(st, 0)) for st in stages]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reason_key(reason: str | None, width: int = 110) -> str:
    """A failure reason with its numbers replaced by ``#`` and cut to ``width`` characters,
    so that the same failure in different trials counts once."""
    if not reason:
        return "-"
    text = re.sub(r"[-+]?\d+(?:\.\d+)?", "#", str(reason)).replace("|", "/")
    return text if len(text) <= width else text[: width - 3] + "..."


def reasons_table(trials: Sequence[Mapping[str, Any]], top: int = 5) -> str:
    """The ``top`` most common failure reasons per method (trials that did not deliver)."""
    lines = ["| method | trials | failure stage | reason (numbers as #) |", "|---|---|---|---|"]
    methods = [m for m in METHODS if any(t.get("method") == m for t in trials)]
    for m in methods:
        counts = Counter(
            (str(t.get("failure_stage") or "-"), reason_key(t.get("failure_reason")))
            for t in trials
            if t.get("method") == m and not t.get("delivery_success")
        )
        for (stage, reason), n in counts.most_common(top):
            lines.append(f"| {m} | {n} | {stage} | {reason} |")
    return "\n".join(lines) if len(lines) > 2 else "No failures."


def gain_sweep_table(sweep: Mapping[str, Mapping[str, Any]]) -> str:
    """Thesis table 7.1 and our gain sweep (hand PBVS, 6 DOF), one row per gain set."""
    lines = [
        "| gain set | lambda_0 / lambda_inf / lambda'_0 | thesis thresholds | thesis conv. time"
        " | trials | reached thresholds | median time to thresholds (s) | reached 1 mm / 1 deg"
        " | median time to 1 mm / 1 deg (s) | grasp |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in sweep.items():
        thesis = THESIS_TABLE_7_1.get(name)
        g = s.get("gain", {})
        th = s.get("table_threshold", {})
        gains = "/".join(_num(g.get(k), "g") for k in ("lambda_0", "lambda_inf", "lambda_prime_0"))
        thr = f"{1000 * th['translation_m']:g} mm / {th['rotation_deg']:g} deg" if th else "-"
        lines.append(
            f"| {name} | {gains} | {thr if thesis else thr + ' (ours)'} | "
            f"{f'{thesis[2]:g} s' if thesis else '-'} | {s['trials']} | "
            f"{_pct(s.get('table_threshold_rate'))} | "
            f"{_num(s.get('median_time_to_table_threshold_s'))} | "
            f"{_pct(s.get('convergence_rate'))} | {_num(s.get('median_time_to_1mm_1deg_s'))} | "
            f"{_pct(s.get('grasp_rate'))} |"
        )
    return "\n".join(lines)


def markdown_report(
    summary: Mapping[str, Mapping[str, Any]],
    meta: Mapping[str, Any],
    sweep: Mapping[str, Mapping[str, Any]] | None = None,
    plots: Sequence[str] = (),
    trials: Sequence[Mapping[str, Any]] = (),
) -> str:
    """The whole ``summary.md``."""
    parts = [
        "# pepper-task bench mission",
        "",
        f"{meta.get('trials_per_method', '?')} seeded trials per method, seeds "
        f"{meta.get('seed', '?')}..{meta.get('last_seed', '?')} (the same scenarios for every "
        f"method), perception `{meta.get('perception', '?')}`, {meta.get('jobs', '?')} "
        f"processes, {_num(meta.get('wall_time_s'), '.0f')} s wall in all."
        + (
            f" INTERRUPTED: {meta.get('unfinished_jobs')} job(s) did not finish; the tables "
            "cover the finished trials only."
            if meta.get("interrupted")
            else ""
        ),
        "",
        "Grasp success: the box at least 5 cm above the table for 2 s while held (robosuite's "
        "lift criterion); delivery success: the person took the box. Rates are over all "
        "trials, 95% Wilson intervals in brackets; times are simulated seconds from the "
        "start of the mission (or of the stage), medians over the trials that reached the "
        "event. Table 8.1's times are the arm servo alone (MoveIt: its planning time); the "
        "thesis adds about 30 s of base servo and puts the whole approach and grasp at about "
        "one minute (section 8.1).",
        "",
        "## Results against thesis table 8.1",
        "",
        markdown_table(summary),
        "",
        "## Where the undelivered trials stopped",
        "",
        failure_table(summary),
        "",
    ]
    if trials:
        parts += ["## Most common failure reasons", "", reasons_table(trials), ""]
    if sweep:
        parts += [
            "## Gain sweep against thesis table 7.1 (hand PBVS, 6 DOF)",
            "",
            "From `pepper-task bench servo` (its TEST MODE pose source: the simulator's poses at "
            "the camera's frame rate and latency, miscalibrated controller model). Times are "
            "simulated seconds from the start of the hand servo.",
            "",
            gain_sweep_table(sweep),
            "",
        ]
    if meta.get("randomisation"):
        parts += ["## Randomisation", ""]
        for k, v in meta["randomisation"].items():
            parts.append(f"- `{k}` = {v}")
        parts.append("")
    if plots:
        parts += ["## Plots", ""] + [f"![{Path(p).stem}]({Path(p).name})" for p in plots] + [""]
    return "\n".join(parts)


# --------------------------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------------------------


def binned_success(
    x: Sequence[float], success: Sequence[bool], bins: int = 4
) -> list[tuple[float, int, int]]:
    """Split the trials into ``bins`` groups of (nearly) equal size by ``x``; per group
    (median x, successes, trials), groups ordered by x. Ties in x stay in input order."""
    order = sorted(range(len(x)), key=lambda i: x[i])
    out = []
    for chunk in np.array_split(np.asarray(order, dtype=int), max(1, min(bins, len(order)))):
        if len(chunk) == 0:
            continue
        xs = [x[i] for i in chunk]
        out.append((float(np.median(xs)), int(sum(bool(success[i]) for i in chunk)), len(chunk)))
    return out


def _plot_success_rates(ax: Any, summary: Mapping[str, Mapping[str, Any]]) -> None:
    """Success rate per method, grasp and delivery, Wilson 95 % bars, the thesis's rate."""
    methods = list(summary)
    xs = np.arange(len(methods))
    for k, (key, label) in enumerate((("grasp", "grasp"), ("delivery", "delivery"))):
        rates = np.array([summary[m][f"{key}_success_rate"] for m in methods])
        lo = np.array([summary[m][f"{key}_success_ci95_low"] for m in methods])
        hi = np.array([summary[m][f"{key}_success_ci95_high"] for m in methods])
        ax.bar(xs + (k - 0.5) * 0.35, rates, 0.35, label=label)
        ax.errorbar(
            xs + (k - 0.5) * 0.35,
            rates,
            yerr=np.clip([rates - lo, hi - rates], 0.0, None),  # rounding: never below 0
            fmt="none",
            ecolor="k",
            capsize=4,
        )
    for i, m in enumerate(methods):
        thesis = THESIS_TABLE_8_1.get(m)
        if thesis is not None:
            ax.plot(
                [i - 0.4, i + 0.4],
                [thesis.success_rate] * 2,
                "r--",
                label="thesis table 8.1" if i == 0 else None,
            )
    ax.set_xticks(xs, [METHOD_LABELS.get(m, m) for m in methods], fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (95% Wilson CI)")
    ax.legend(fontsize=8)
    ax.set_title("Mission success per method")


def _plot_time_to_grasp(
    ax: Any, trials: Sequence[Mapping[str, Any]], methods: Sequence[str]
) -> None:
    """Time to grasp of the successful grasps, a box and the points per method."""
    data = [
        finite(t.get("time_to_grasp_s") for t in trials if t["method"] == m and t["grasp_success"])
        for m in methods
    ]
    if not any(data):
        ax.text(0.5, 0.5, "no successful grasps", ha="center", transform=ax.transAxes)
    for i, d in enumerate(data):
        if d:
            ax.boxplot([d], positions=[i], widths=0.5)
            jitter = np.linspace(-0.15, 0.15, len(d)) if len(d) > 1 else np.zeros(1)
            ax.plot(i + jitter, d, "o", alpha=0.6)
    ax.set_xticks(range(len(methods)), [METHOD_LABELS.get(m, m) for m in methods], fontsize=8)
    ax.set_xlim(-0.6, len(methods) - 0.4)
    ax.set_ylabel("time to grasp [s, simulated]")
    ax.set_title("Time to grasp (successful grasps)")


def _plot_success_vs_calibration(
    ax: Any, trials: Sequence[Mapping[str, Any]], methods: Sequence[str], unit: str
) -> None:
    """Grasp success against the calibration error of the controller's model (quartiles)."""
    for m in methods:
        mine = [t for t in trials if t["method"] == m and finite([t.get("calibration_error")])]
        if not mine:
            continue
        bins = binned_success(
            [float(t["calibration_error"]) for t in mine], [t["grasp_success"] for t in mine]
        )
        cx = np.array([b[0] for b in bins])
        rate = np.array([b[1] / b[2] for b in bins])
        ci = np.array([wilson_interval(b[1], b[2]) for b in bins])
        yerr = np.clip([rate - ci[:, 0], ci[:, 1] - rate], 0.0, None)
        ax.errorbar(cx, rate, yerr=yerr, marker="o", capsize=3, label=m)
    ax.set_xlabel(f"calibration error: hand position at the camera [{unit}]")
    ax.set_ylabel("grasp success rate (quartile bins)")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=8)
    ax.set_title("Grasp success against calibration error")


def write_plots(
    out: Path,
    trials: Sequence[Mapping[str, Any]],
    summary: Mapping[str, Mapping[str, Any]],
    calibration_unit: str = "mm",
) -> list[str]:
    """Success rates with CI bars, time-to-grasp distribution, success against calibration
    error; PNG files in ``out``, returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(summary)
    plots = (
        ("success_rate.png", lambda ax: _plot_success_rates(ax, summary)),
        ("time_to_grasp.png", lambda ax: _plot_time_to_grasp(ax, trials, methods)),
        (
            "success_vs_calibration.png",
            lambda ax: _plot_success_vs_calibration(ax, trials, methods, calibration_unit),
        ),
    )
    paths: list[str] = []
    for name, draw in plots:
        fig, ax = plt.subplots(figsize=(7, 4))
        draw(ax)
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(str(path))
    return paths
